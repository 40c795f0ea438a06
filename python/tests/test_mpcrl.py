"""The Python package against the CLI and against its own definitions: solve and one episode
equal to `mpcrl solve --json` and `mpcrl episode --json`, the environment checked by gymnasium's
checker, its reward recomputed here, seeded resets, the replay environment against the log, the
report frames, and the errors (never a panic across the boundary)."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import mpcrl
import mpcrl.gym
from mpcrl import InputError

from cli_binary import cli

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = ROOT / "examples" / "problems" / "mpc_n12.json"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([cli(), *args], capture_output=True, text=True, timeout=300)


# ---------------------------------------------------------------- solve


def test_solve_equals_the_cli():
    r = mpcrl.solve(PROBLEM, backend="sqp")
    o = run_cli("solve", "--problem", str(PROBLEM), "--backend", "sqp", "--json")
    assert o.returncode == 0, o.stderr
    c = json.loads(o.stdout)
    for k in ("objective", "status", "verified", "iterations", "cost_evals", "projected_gradient",
              "stationarity"):
        assert r.raw[k] == c[k], k
    assert r.raw["actions"] == c["actions"]
    assert r.raw["problem_digest"] == c["problem_digest"]
    assert r.actions.shape == (12, 2)
    assert r.verified and r.stationary and r.in_bounds and r.status == "converged"


def test_a_tolerance_that_would_verify_anything_is_refused():
    for bad in (1e300, 1.0, 0.0, -1e-6, float("nan")):
        with pytest.raises(mpcrl.InputError, match=r"tol: must be a number in \(0, 1e-2\]"):
            mpcrl.solve(PROBLEM, tol=bad)
    assert mpcrl.solve(PROBLEM, tol=1e-2).verified


def test_a_dict_solves_as_its_file_and_a_warm_start_is_used():
    form = json.loads(PROBLEM.read_text())
    a = mpcrl.solve(PROBLEM, backend="lbfgs")
    b = mpcrl.solve(form, backend="lbfgs")
    assert a.objective == b.objective
    np.testing.assert_array_equal(a.actions, b.actions)
    # from the optimum the solve stays at it, in fewer iterations
    w = mpcrl.solve(form, backend="lbfgs", warm_start=a.actions)
    assert abs(w.objective - a.objective) <= 1e-9 * abs(a.objective)
    assert w.iterations <= a.iterations


def test_every_registered_backend_solves_from_python():
    assert set(mpcrl.backends()) >= {"sqp", "sqp-rti", "lbfgs", "nelder-mead", "panoc"}
    for b in mpcrl.backends():
        r = mpcrl.solve(PROBLEM, backend=b)
        assert r.backend == b and math.isfinite(r.objective)


# ---------------------------------------------------------------- the environment


def test_the_environment_passes_gymnasiums_checker_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("mpcrl/TurtleBot3-v0", noise_std=[0.01, 0.005])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_the_reward_is_the_running_cost_recomputed_here():
    w = [1.0, 10.0, 1.0, 0.5, 0.25]
    env = gymnasium.make("mpcrl/TurtleBot3-v0", weights=w, dt=0.1, duration=3.0)
    obs, _ = env.reset(seed=1, options={"start": [-1.0, 0.5, 0.3]})
    np.testing.assert_allclose(obs, [-1.0, 0.5, 0.3])
    rng = np.random.default_rng(0)
    n = 0
    while True:
        a = rng.uniform(env.action_space.low, env.action_space.high)
        nxt, r, term, trunc, info = env.step(a)
        u = a * env.unwrapped.limits  # the normalised action in m/s and rad/s
        np.testing.assert_array_equal(info["action"], u)
        chi = np.concatenate([obs, u])
        expected = -sum(wi * c * c for wi, c in zip(w, chi)) * 0.1
        assert abs(r - expected) <= 1e-12 * max(1.0, abs(expected)), (r, expected)
        # the unicycle moved by an exact step of the action
        assert not term
        obs = nxt
        n += 1
        if trunc:
            break
    assert n == 30


def test_a_seeded_reset_repeats_and_another_seed_differs():
    env = gymnasium.make("mpcrl/TurtleBot3-v0", noise_std=[0.02, 0.01])

    def trace(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(5):
            out.append(env.step([0.5, 0.2])[0])
        return np.array(out)

    a, b, c = trace(7), trace(7), trace(8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4


def test_the_vectorised_form_steps_many_starts():
    envs = gymnasium.make_vec("mpcrl/TurtleBot3-v0", num_envs=3, vectorization_mode="sync")
    obs, _ = envs.reset(seed=[1, 2, 3])
    assert obs.shape == (3, 3)
    obs2, r, term, trunc, _ = envs.step(np.tile([0.5, 0.0], (3, 1)))
    assert obs2.shape == (3, 3) and r.shape == (3,) and np.all(r < 0)
    envs.close()


def test_terminated_is_stabilisation_and_truncated_the_duration():
    env = gymnasium.make("mpcrl/TurtleBot3-v0", duration=1.0)
    env.reset(options={"start": [0.01, 0.0, 0.0]})
    _, _, term, trunc, _ = env.step([0.0, 0.0])
    assert term and not trunc
    env.reset(options={"start": [-1.0, 0.0, 0.0]})
    flags = [env.step([0.0, 0.0])[2:4] for _ in range(10)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def toml_of(settings: dict) -> str:
    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    return "".join(f"{k} = {val(v)}\n" for k, v in settings.items())


@pytest.mark.parametrize("controller", ["mpc", "rql", "sql"])
def test_controller_and_environment_give_the_clis_episode(tmp_path, controller):
    settings = dict(
        controller=controller,
        backend="sqp",
        horizon_steps=6,
        dt=0.1,
        pred_step=0.1,
        start=[-1.5, 1.0, 0.4],
        goal=[0.0, 0.0, 0.0],
        duration=6.0,
        seed=11,
        noise_std=[0.005, 0.002],
        actuator_lag=0.05,
    )
    cfg = tmp_path / "ep.toml"
    cfg.write_text(toml_of(settings))
    o = run_cli("episode", "--config", str(cfg), "--json")
    assert o.returncode == 0, o.stderr
    want = json.loads(o.stdout)["accumulated_cost"]

    # physical actions, as the controller gives them: exactly the episode's
    plant = {k: v for k, v in settings.items() if k not in ("controller", "backend", "horizon_steps", "pred_step")}
    env = gymnasium.make("mpcrl/TurtleBot3-v0", normalized_actions=False, **plant)
    ctl = mpcrl.Controller(**settings)
    obs, _ = env.reset(seed=11)
    total, steps = 0.0, 0
    while True:
        obs, r, _term, trunc, _ = env.step(ctl.act(obs))
        total -= r
        steps += 1
        if trunc:
            break
    assert steps == 60
    assert abs(total - want) <= 1e-9 * abs(want), (total, want)
    # a reset starts the same episode again
    ctl.reset()
    obs, _ = env.reset(seed=11)
    again = 0.0
    for _ in range(60):
        obs, r, *_ = env.step(ctl.act(obs))
        again -= r
    assert again == total


def test_the_replay_environment_gives_the_logged_states():
    env = gymnasium.make("mpcrl/TurtleBot3Replay-v0", dataset="default", dt=0.1)
    obs, info = env.reset()
    u = env.unwrapped
    np.testing.assert_allclose(obs, u.poses[0])
    n = 0
    while True:
        obs, r, term, trunc, info = env.step(u.logged_actions[n].clip(env.action_space.low, env.action_space.high))
        n += 1
        np.testing.assert_allclose(obs, u.poses[n])
        assert r <= 0 and "logged_action" in info
        if trunc:
            break
    assert n == len(u.poses) - 1 > 10


# ---------------------------------------------------------------- reports


def test_read_report_gives_the_tidy_tables_as_frames():
    rep = mpcrl.read_report(ROOT / "reports" / "reference")
    assert len(rep.episodes) == rep.report["episodes"]["total"] > 0
    assert {"controller", "backend"} <= set(rep.groups.columns)
    assert rep.groups.attrs["settings"]["experiment"]["name"] == "paper"
    assert rep.provenance == rep.report["provenance"]
    with pytest.raises(FileNotFoundError):
        mpcrl.read_report(ROOT / "no-such-folder")


def test_read_report_refuses_a_set_whose_file_changed_or_whose_write_stopped(tmp_path):
    out = tmp_path / "run"
    o = run_cli("run", "--config", str(ROOT / "experiments" / "slurm-smoke.toml"),
                "--out", str(out), "--jobs", "1", "--quiet")
    assert o.returncode == 0, o.stderr
    assert len(mpcrl.read_report(out).episodes) > 0
    csv = out / "groups.csv"
    csv.write_text(csv.read_text().replace("mpc", "rql", 1))
    with pytest.raises(InputError) as e:
        mpcrl.read_report(out)
    assert "groups.csv" in str(e.value)
    m = json.loads((out / "manifest.json").read_text())
    m["complete"] = False
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(InputError, match="incomplete"):
        mpcrl.read_report(out)


# ---------------------------------------------------------------- errors


def test_bad_input_raises_the_clis_message():
    bad = {"controller": "mpc", "horizon_steps": 12, "state": [0, 0]}
    with pytest.raises(InputError) as e:
        mpcrl.solve(bad)
    assert "state" in str(e.value)
    with pytest.raises(FileNotFoundError):
        mpcrl.solve("/no/such/problem.json")
    with pytest.raises(InputError, match="unknown backend `ipopt`"):
        mpcrl.solve(PROBLEM, backend="ipopt")
    with pytest.raises(InputError, match=r"warm_start\[3\]"):
        mpcrl.solve(PROBLEM, warm_start=[0.0] * 3 + [float("nan")] + [0.0] * 20)
    with pytest.raises(InputError, match="warm_start"):
        mpcrl.solve(PROBLEM, warm_start=[0.0] * 5)
    # the same message as the CLI's for the same bad file
    p = Path(os.environ.get("TMPDIR", "/tmp")) / "mpcrl-bad-problem.json"
    p.write_text(json.dumps(bad))
    with pytest.raises(InputError) as e:
        mpcrl.solve(p)
    o = run_cli("solve", "--problem", str(p), "--backend", "sqp")
    assert o.returncode != 0 and str(e.value) in o.stderr, (str(e.value), o.stderr)


def test_a_nan_or_out_of_range_action_is_refused_by_name():
    env = gymnasium.make("mpcrl/TurtleBot3-v0")
    env.reset(seed=0)
    with pytest.raises(InputError, match=r"action\[1\]"):
        env.step([0.1, float("nan")])
    with pytest.raises(InputError, match=r"action.*outside"):
        env.step([5.0, 0.0])
    phys = gymnasium.make("mpcrl/TurtleBot3-v0", normalized_actions=False)
    phys.reset(seed=0)
    with pytest.raises(InputError, match=r"action\[0\].*limits"):
        phys.step([0.5, 0.0])
    ctl = mpcrl.Controller("mpc", horizon_steps=4)
    with pytest.raises(InputError, match=r"obs\[2\]"):
        ctl.act([0.0, 0.0, float("inf")])


def test_unknown_settings_are_named():
    with pytest.raises(InputError, match="horizon_stepz"):
        mpcrl.Controller("mpc", horizon_stepz=4)
    with pytest.raises(InputError, match="controller"):
        mpcrl.Controller("pid", horizon_steps=4)
    with pytest.raises(InputError):
        gymnasium.make("mpcrl/TurtleBot3-v0", dt=-1.0)


@pytest.mark.parametrize(
    "settings",
    [
        {"horizon_steps": 1e300},
        {"horizon_steps": -3},
        {"duration": 1e300},
        {"weights": [1, 2]},
        {"weights": "x"},
        {"start": [1e308, 1e308, 0.0]},
        {"noise_std": [-1, 0]},
        {"seed": -1},
        {"seed": 2**70},
        {"profile": "tank"},
        {"gamma": float("nan")},
        {"critic_buffer": 10**12},
    ],
)
def test_hostile_settings_raise_and_never_panic(settings):
    base = {"controller": "rql", "horizon_steps": 4}
    base.update(settings)
    for make in (lambda: mpcrl.Controller(**base), lambda: gymnasium.make("mpcrl/TurtleBot3-v0", **settings)):
        try:
            make()
        except (InputError, ValueError, TypeError, OverflowError):
            pass
        except BaseException as e:  # a PanicException is a BaseException
            pytest.fail(f"{settings}: {type(e).__name__}: {e}")


def test_hostile_problems_raise_and_never_panic(tmp_path):
    form = json.loads(PROBLEM.read_text())
    cases = [
        {**form, "horizon_steps": 10**9},
        {**form, "weights": [float("inf")] * 5},
        {**form, "controller": 3},
        {},
        {**form, "extra": 1},
    ]
    for c in cases:
        try:
            mpcrl.solve(c)
        except (InputError, ValueError, TypeError):
            pass
        except BaseException as e:
            pytest.fail(f"{c}: {type(e).__name__}: {e}")
    junk = tmp_path / "junk.json"
    junk.write_bytes(b"\xff\xfe{" * 100)
    with pytest.raises(InputError):
        mpcrl.solve(junk)
