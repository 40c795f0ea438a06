"""The batched forms against the one-by-one forms they stand for: the vector environment (one Rust
call per step) against Gymnasium's own SyncVectorEnv over the single environment, step for step
under the same seeds in both autoreset modes; solve_batch against solve; act_batch against one
controller per observation."""

from __future__ import annotations

import copy
import warnings
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import mpcrl
import mpcrl.gym
from mpcrl import InputError

ROOT = Path(__file__).resolve().parents[2]
PROBLEMS = sorted((ROOT / "examples" / "problems").glob("*.json"))

# near the goal, so that episodes terminate (within 5 cm and 0.1 rad) as well as truncate (1 s)
SETTINGS: dict[str, Any] = {
    "start": [0.04, 0.0, 0.05],
    "duration": 1.0,
    "noise_std": [0.005, 0.01],
    "actuator_lag": 0.05,
}


def pair(n: int, mode: AutoresetMode) -> tuple[Any, Any]:
    sync = gymnasium.make_vec(
        "mpcrl/TurtleBot3-v0",
        num_envs=n,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        **SETTINGS,
    )
    vec = gymnasium.make_vec(
        "mpcrl/TurtleBot3-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        autoreset_mode=mode,
        **SETTINGS,
    )
    return sync, vec


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("seed", [11, [3, None, 5, 8]])
def test_the_vector_env_equals_sync_vector_env_step_for_step(mode: AutoresetMode, seed: Any) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make_vec warns on an undeclared autoreset mode
        sync, vec = pair(4, mode)
    assert isinstance(sync, SyncVectorEnv)
    assert isinstance(vec, mpcrl.gym.TurtleBot3VectorEnv)
    assert vec.metadata["autoreset_mode"] is mode
    for a in ("observation_space", "action_space", "single_observation_space",
              "single_action_space"):
        assert getattr(sync, a) == getattr(vec, a), a
    if isinstance(seed, list) and None in seed:
        # an unseeded plant draws its noise seed from OS entropy: only the seeded ones compare
        r, v = sync.reset(seed=seed), vec.reset(seed=seed)
        for i, s in enumerate(seed):
            if s is not None:
                assert np.array_equal(r[0][i], v[0][i])
        return
    r, v = sync.reset(seed=seed), vec.reset(seed=seed)
    assert data_equivalence(r, v, exact=True), (r, v)
    sync.action_space.seed(0)
    ends = {"terminated": 0, "truncated": 0}
    for t in range(60):
        act = sync.action_space.sample()
        r, v = sync.step(act), vec.step(copy.deepcopy(act))
        assert data_equivalence(r, v, exact=True), (t, r, v)
        assert vec.observation_space.contains(v[0])
        ends["terminated"] += int(r[2].sum())
        ends["truncated"] += int(r[3].sum())
    # both kinds of ending (and so both kinds of autoreset) were compared
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends
    sync.close()
    vec.close()


def test_the_default_vectorisation_is_the_rust_batch() -> None:
    vec = gymnasium.make_vec("mpcrl/TurtleBot3-v0", num_envs=2)
    assert isinstance(vec.unwrapped, mpcrl.gym.TurtleBot3VectorEnv)
    obs, info = vec.reset(seed=0)
    assert obs.shape == (2, 3) and obs.dtype == np.float64
    assert vec.observation_space.contains(obs)
    vec.close()
    with pytest.raises(gymnasium.error.ClosedEnvironmentError):
        vec.step(np.zeros((2, 2)))


def test_a_bad_action_refuses_the_whole_step() -> None:
    sync, vec = pair(3, AutoresetMode.NEXT_STEP)
    vec.reset(seed=1)
    sync.reset(seed=1)
    bad = np.zeros((3, 2))
    bad[1] = [0.5, np.nan]
    with pytest.raises(InputError, match=r"TurtleBot3-v0\[1\]"):
        vec.step(bad)
    bad[1] = [1.5, 0.0]
    with pytest.raises(InputError, match=r"TurtleBot3-v0\[1\]"):
        vec.step(bad)
    with pytest.raises(InputError, match="shape"):
        vec.step(np.zeros((2, 2)))
    # no plant moved: the next good step equals the sync environment's first step
    good = np.full((3, 2), 0.3)
    assert data_equivalence(sync.step(good), vec.step(good), exact=True)
    with pytest.raises(InputError, match="autoreset_mode"):
        mpcrl.gym.TurtleBot3VectorEnv(2, autoreset_mode=AutoresetMode.DISABLED)


def result_fields(r: mpcrl.SolveResult) -> tuple[Any, ...]:
    return (r.actions.tolist(), r.objective, r.status, r.verified, r.iterations, r.stationarity)


@pytest.mark.parametrize("threads", [1, 2])
def test_solve_batch_equals_one_by_one_solves(threads: int) -> None:
    problems: list[Any] = [*PROBLEMS, *PROBLEMS]
    starts: list[Any] = [None, None, np.full(24, 0.01), None]
    for backend in ("sqp", "lbfgs"):
        batch = mpcrl.solve_batch(problems, backend=backend, warm_starts=starts, threads=threads)
        alone = [mpcrl.solve(p, backend=backend, warm_start=w) for p, w in zip(problems, starts)]
        assert [result_fields(b) for b in batch] == [result_fields(a) for a in alone]
    with pytest.raises(InputError, match=r"problems\[1\]"):
        mpcrl.solve_batch([PROBLEMS[0], {"controller": "mpc"}])
    with pytest.raises(InputError, match="threads"):
        mpcrl.solve_batch(PROBLEMS, threads=0)


def test_act_batch_equals_one_controller_per_observation() -> None:
    settings: dict[str, Any] = {"horizon_s": 0.5, "dt": 0.1}
    batch = mpcrl.Controller("rql", **settings)
    alone = [mpcrl.Controller("rql", **settings) for _ in range(3)]
    env = mpcrl.gym.TurtleBot3VectorEnv(
        3, normalized_actions=False, duration=5.0, noise_std=[0.005, 0.01]
    )
    obs, _ = env.reset(seed=4, options={"start": [-1.0, 0.5, 0.3]})
    for _ in range(20):
        u = batch.act_batch(obs, threads=2)
        one = np.array([c.act(o) for c, o in zip(alone, obs)])
        assert np.array_equal(u, one)
        assert [b["status"] for b in batch.last_batch] == [c.last["status"] for c in alone]
        obs, *_ = env.step(u)
    with pytest.raises(InputError, match="batch of 3"):
        batch.act_batch(obs[:2])
    batch.reset()
    assert batch.act_batch(obs[:2]).shape == (2, 2)


def test_physical_is_the_steps_own_action_check() -> None:
    env = gymnasium.make("mpcrl/TurtleBot3-v0").unwrapped
    assert np.array_equal(env.physical([1.0, -1.0]), [0.22, -2.48])
    with pytest.raises(InputError, match=r"action\[0\]"):
        env.physical([2.0, 0.0])
    with pytest.raises(InputError, match=r"action\[1\]"):
        env.physical([0.0, float("nan")])
