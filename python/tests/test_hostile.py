"""Hostile input across the boundary: every public entry point walked with hostile arguments in
a subprocess (hostile_walk.py), which must end by itself with every hostile call raised as a
Python exception, never a signal, a hang or a PanicException; and the environments' and the
report reader's checks, each named as the CLI names them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import mpcrl
import mpcrl.gym
from mpcrl import InputError

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

#: Calls of the walk that may return: hostile in form only, or made legal since.
MAY_RETURN = {"act from another thread", "act 1e308"}

#: What the message of a call must hold (the field, the file, the rule).
NAMES = {
    "solve repeat 4e9": "repeat",
    "solve core repeat 4e9": "repeat",
    "solve tol 1e300": "tol",
    "solve warm_start 10**6": "warm_start",
    "solve dict nested nan": "state[1]",
    "solve fifo": "FIFO",
    "solve dev zero": "character device",
    "Controller horizon 1e9": "horizon_steps",
    "Controller weights nan": "weights",
    "act nan": "obs[0]",
    "act 10**6": "obs",
    "make weights negative": "weights[1]",
    "make goal nan": "goal",
    "reset options goal nan": "options.goal[0]",
    "reset options goal far": "observation space",
    "reset options unknown": "speed",
    "step nan": "action[0]",
    "step 3": "action",
    "step 1e308": "action[0]",
    "step past truncation": "call reset()",
    "step after close": "closed",
    "replay weights negative": "weights[1]",
    "replay weights nan": "weights[1]",
    "replay weights two": "weights",
    "replay goal nan": "goal[0]",
    "replay dt 1e-300": "resampling",
    "replay dt nan": "dt",
    "replay profile": "profile",
    "replay dataset fifo": "FIFO",
    "replay dataset dev zero": "character device",
    "replay past end": "call reset()",
    "read_report fifo report": "FIFO",
    "read_report fifo manifest": "manifest.json",
    "read_report fifo episodes": "episodes.csv",
    "read_report deep": "report.json",
    "read_report list": "schema_version",
    "read_report non-utf8": "report.json",
    "read_report version 1": "schema_version",
    "read_report version 999": "schema_version",
    "read_report version none": "schema_version",
    "read_report rate 7.5": "success_rate",
    "read_report dup group": "groups[1]",
    "check_manifest fifo": "FIFO",
    "episode_settings nan in list": "start[1]",
}

#: The exception types some calls must raise (gymnasium's rules of order).
TYPES = {
    "step past truncation": "ResetNeeded",
    "replay past end": "ResetNeeded",
    "replay step before reset": "ResetNeeded",
    "step after close": "ClosedEnvironmentError",
}


def test_every_entry_point_raises_on_hostile_input_and_nothing_aborts(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    try:
        p = subprocess.run(
            [sys.executable, str(HERE / "hostile_walk.py"), str(tmp_path)],
            capture_output=True,
            text=True,
            timeout=900,
        )
    except subprocess.TimeoutExpired:
        pytest.fail("the hostile walk hung (a reader blocked on a FIFO?)")
    assert p.returncode == 0, f"the walk ended with {p.returncode} (a signal if negative):\n{p.stderr[-3000:]}"
    rows = [json.loads(line) for line in p.stdout.splitlines() if line.startswith("{")]
    assert rows and rows[-1]["call"] == "end", p.stdout[-2000:]
    rows = rows[:-1]
    assert len(rows) >= 70, len(rows)
    calls = {r["call"]: r for r in rows}
    problems = []
    for r in rows:
        c = r["call"]
        if r["outcome"] == "panic":
            problems.append(f"{c}: {r['type']} (a BaseException): {r['message'][:200]}")
        elif r["outcome"] == "returned" and c not in MAY_RETURN:
            problems.append(f"{c}: accepted")
    for c, needle in NAMES.items():
        r = calls.get(c)
        if r is None:
            problems.append(f"{c}: not walked")
        elif r["outcome"] == "raised" and needle not in r["message"]:
            problems.append(f"{c}: the message does not name {needle!r}: {r['message'][:300]}")
    for c, t in TYPES.items():
        if calls[c]["type"] != t:
            problems.append(f"{c}: raised {calls[c]['type']}, not {t}")
    assert calls["act from another thread"]["outcome"] == "returned", calls["act from another thread"]
    assert not problems, "\n".join(problems)


def test_a_controller_gives_the_same_actions_from_any_thread():
    settings = dict(horizon_steps=6, start=[-1.0, 0.5, 0.2])
    obs = [[-1.0, 0.5, 0.2], [-0.95, 0.49, 0.25], [-0.9, 0.47, 0.3]]
    here = mpcrl.Controller("rql", **settings)
    want = [here.act(o) for o in obs]
    there = mpcrl.Controller("rql", **settings)
    got = []

    def act(o):
        got.append(there.act(o))

    for o in obs:  # one thread per step, each a different one
        t = threading.Thread(target=act, args=(o,))
        t.start()
        t.join(120)
    np.testing.assert_array_equal(np.array(got), np.array(want))
    np.testing.assert_array_equal(here.critic_weights, there.critic_weights)


def test_a_reset_goal_is_held_to_the_new_goal_and_observations_stay_in_the_space():
    env = gymnasium.make("mpcrl/TurtleBot3-v0", start=[-2.0, -2.0, 0.0], duration=5.0)
    space = env.observation_space
    # a goal moved next to the start: allowed, and every observation is inside the space
    obs, _ = env.reset(seed=0, options={"goal": [-2.5, -1.5, 1.0]})
    assert space.contains(obs), obs
    for _ in range(50):
        obs, _r, _t, trunc, _ = env.step([1.0, 0.3])
        assert space.contains(obs), obs
    # the make()-time distance from the default start is allowed
    obs, _ = env.reset(seed=0, options={"start": [-2.0, -2.0, 0.0]})
    assert space.contains(obs)
    # a goal the same distance away, elsewhere: allowed
    env.reset(seed=0, options={"goal": [-4.0, -4.0, 0.0]})
    # farther: refused, naming the rule, before any step
    with pytest.raises(InputError, match="observation space"):
        env.reset(seed=0, options={"goal": [3.0, 3.0, 0.0]})
    with pytest.raises(InputError, match="observation space"):
        env.reset(seed=0, options={"start": [5.0, 0.0, 0.0], "goal": [-5.0, 0.0, 0.0]})


def test_stepping_after_the_end_or_after_close_raises_and_after_terminated_warns():
    env = gymnasium.make("mpcrl/TurtleBot3-v0", duration=0.3).unwrapped
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step([0.0, 0.0])
    env.reset(seed=0, options={"start": [0.01, 0.0, 0.0]})
    _, _, term, trunc, _ = env.step([0.0, 0.0])
    assert term and not trunc
    with pytest.warns(UserWarning, match="after terminated"):
        env.step([0.0, 0.0])
    _, _, _, trunc, _ = env.step([0.0, 0.0])
    assert trunc
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step([0.0, 0.0])
    env.reset(seed=0)
    env.step([0.0, 0.0])
    env.close()
    with pytest.raises(gymnasium.error.ClosedEnvironmentError):
        env.step([0.0, 0.0])
    with pytest.raises(gymnasium.error.ClosedEnvironmentError):
        env.reset()


def test_the_replay_checks_its_settings_as_an_episode_file_and_ends_in_truncated():
    for kw, needle in [
        ({"weights": (1.0, -1.0, 1.0, 0.0, 0.0)}, r"weights\[1\]"),
        ({"weights": (1.0, float("nan"), 1.0, 0.0, 0.0)}, r"weights\[1\]"),
        ({"weights": (1.0, 1.0)}, "weights"),
        ({"goal": (0.0, 0.0, float("nan"))}, r"goal\[2\]"),
    ]:
        with pytest.raises(InputError, match=needle):
            gymnasium.make("mpcrl/TurtleBot3Replay-v0", **kw)
    env = gymnasium.make("mpcrl/TurtleBot3Replay-v0").unwrapped
    env.reset()
    n = len(env.poses)
    flags = [env.step([0.0, 0.0])[3] for _ in range(n - 1)]
    assert flags[-1] and not any(flags[:-1])
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step([0.0, 0.0])
    env.reset()
    env.step([0.0, 0.0])


def test_the_replay_sees_the_log_in_the_goal_frame_of_the_harness():
    goal = (0.3, -0.2, 2.5)
    env = gymnasium.make("mpcrl/TurtleBot3Replay-v0", goal=goal).unwrapped
    raw = gymnasium.make("mpcrl/TurtleBot3Replay-v0").unwrapped.poses  # goal at the origin
    c, s = np.cos(goal[2]), np.sin(goal[2])
    dx, dy = raw[:, 0] - goal[0], raw[:, 1] - goal[1]
    np.testing.assert_allclose(env.poses[:, 0], c * dx + s * dy, atol=1e-12)
    np.testing.assert_allclose(env.poses[:, 1], -s * dx + c * dy, atol=1e-12)
    assert np.all(np.abs(env.poses[:, 2]) <= np.pi)
    d = np.angle(np.exp(1j * (env.poses[:, 2] - (raw[:, 2] - goal[2]))))
    np.testing.assert_allclose(d, 0.0, atol=1e-9)


def test_read_report_refuses_an_unsealed_folder_that_breaks_the_schema(tmp_path):
    ref = ROOT / "reports" / "reference"
    good = json.loads((ref / "report.json").read_text())
    for name, report, needle in [
        ("v1", {**good, "schema_version": 1}, "schema_version"),
        ("none", {k: v for k, v in good.items() if k != "schema_version"}, "schema_version"),
        ("rate", {**good, "groups": [{**good["groups"][0], "success_rate": 7.5}]}, "success_rate"),
    ]:
        d = tmp_path / name
        d.mkdir()
        for f in ("episodes.csv", "groups.csv"):
            (d / f).write_bytes((ref / f).read_bytes())
        (d / "report.json").write_text(json.dumps(report))
        with pytest.raises(InputError, match=needle) as e:
            mpcrl.read_report(d)
        assert "report.json" in str(e.value)
