"""Gymnasium environments of the TurtleBot3; importing this module registers
``mpcrl/TurtleBot3-v0`` (the model plant) and ``mpcrl/TurtleBot3Replay-v0`` (a logged recording).

``TurtleBot3-v0`` runs the harness's model plant (exact unicycle step, seeded measurement noise,
the actuator's delay, lags and gains) with a profile's limits, in the goal frame:

- observation: the observed pose [x, y, θ] in the goal frame (θ in [−π, π]; x and y within the
  start's distance to the goal plus v_max times the duration, six deviations of the position
  noise and 1 m, which no episode leaves); a reset's ``options`` start and goal are held to the
  bound of the settings given at make();
- action: [v, ω] as a share of the profile's box, in [−1, 1]² (gymnasium's checker asks for a
  normalised box): the plant applies (a₀·v_max, a₁·ω_max); ``normalized_actions=False`` takes
  [v, ω] in m/s and rad/s inside the profile's box instead; ``env.unwrapped.normalise(u)`` turns
  a physical action (a :class:`mpcrl.Controller`'s) into the first form. An action outside the
  box, or not finite, is refused by name and never reaches the plant;
- reward: −ρ(χ)·δ, the running cost of the true state before the step and the action, χᵀRχ with
  the settings' diagonal weights R, times the control period δ;
- terminated: the true state within the stabilisation tolerances (5 cm, 0.1 rad);
- truncated: the episode's duration reached.

A step after the episode's duration (truncated), or before the first reset, raises
``gymnasium.error.ResetNeeded``; a step after terminated warns once and goes on (the CLI's
episodes run to their duration, and so may this one); any call after ``close()`` raises
``gymnasium.error.ClosedEnvironmentError``. The settings are checked in Rust by the validators of
an episode file, so the environment refuses what the CLI refuses, naming the field.

Vectorised: ``gymnasium.make_vec("mpcrl/TurtleBot3-v0", num_envs=K)`` (the
``vector_entry_point``, :class:`TurtleBot3VectorEnv`) steps K plants in one Rust call with the GIL
released, autoresetting as ``autoreset_mode=`` says (``NEXT_STEP``, the default, or
``SAME_STEP``); ``vectorization_mode="sync"`` gives Gymnasium's ``SyncVectorEnv`` over K single
environments instead, which it equals step for step under the same seeds.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Optional, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core, episode_settings
from ._core import InputError

#: The default settings: the paper protocol's plant (no noise, no actuator lag) from its first
#: start, 20 s at δ = 0.1 s.
DEFAULTS: dict[str, Any] = {
    "start": [-2.0, -2.0, 0.0],
    "goal": [0.0, 0.0, 0.0],
    "duration": 20.0,
    "dt": 0.1,
    "weights": [1.0, 10.0, 1.0, 0.0, 0.0],
    "profile": "paper",
}

# the plant ignores the actor's settings, but an episode's settings need them to be valid
_ACTOR = {"controller": "mpc", "backend": "sqp", "horizon_steps": 2}


def _obs_space(reach: float) -> spaces.Box:
    """Positions within `reach` metres of the goal, headings in [−π, π]."""
    return spaces.Box(
        low=np.array([-reach, -reach, -math.pi]),
        high=np.array([reach, reach, math.pi]),
        dtype=np.float64,
    )


def _action_space(v_max: float, w_max: float) -> spaces.Box:
    return spaces.Box(
        low=np.array([-v_max, -w_max]), high=np.array([v_max, w_max]), dtype=np.float64
    )


def _obs(v: Any) -> np.ndarray:
    o = np.asarray(v, dtype=np.float64)
    # the heading is in [−π, π] already; guard the box's closed ends against round-off
    o[2] = min(max(o[2], -math.pi), math.pi)
    return o


def _pose(what: str, v: Any) -> list[float]:
    """Three numbers of a pose (checked finite in Rust, which names the field)."""
    try:
        p = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{what}: must be three numbers [x, y, θ], got {v!r}") from None
    if p.shape != (3,):
        raise InputError(f"{what}: must be three numbers [x, y, θ], got {p.size}")
    if not np.all(np.isfinite(p)):
        i = int(np.flatnonzero(~np.isfinite(p))[0])
        raise InputError(f"{what}[{i}]: is not a finite number ({p[i]})")
    return [float(x) for x in p]


def _action(action: Any) -> Any:
    """An action as a list of floats (its checks are Rust's: count, finite, box)."""
    if isinstance(action, np.ndarray):
        return action.ravel().tolist()
    if isinstance(action, list):
        return action  # Rust takes the floats, and names a non-number
    try:
        return [float(x) for x in np.asarray(action, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise InputError(f"action: must be two numbers [v, ω], got {action!r}") from None


class _Closable(gymnasium.Env):
    """The close rule both environments share: after ``close()`` any reset() or step() raises
    ``gymnasium.error.ClosedEnvironmentError``."""

    _name = "env"
    _closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise gymnasium.error.ClosedEnvironmentError(
                f"{self._name}: the environment is closed: make a new one"
            )

    def close(self) -> None:
        """Closes the environment: any later reset() or step() raises."""
        self._closed = True
        super().close()


class TurtleBot3Env(_Closable):
    """The model plant of an episode of the given settings (those of an episode file: start,
    goal, duration, dt, weights, profile, noise_std, actuator_lag or plant, seed)."""

    metadata = {"render_modes": []}
    _name = "TurtleBot3-v0"

    def __init__(
        self,
        render_mode: Optional[str] = None,
        normalized_actions: bool = True,
        **settings: Any,
    ):
        self.settings = {**DEFAULTS, **settings}
        self._plant = _core.Plant(self._json({}))
        v_max, w_max = self._plant.limits()
        self.limits = np.array([v_max, w_max])
        self.normalized_actions = normalized_actions
        weights, dt, steps, goal = self._plant.settings()
        self.weights = np.asarray(weights)
        self.dt = dt
        self.max_steps = steps
        self.action_space = (
            _action_space(1.0, 1.0) if normalized_actions else _action_space(v_max, w_max)
        )
        #: how far from the goal an episode of these settings can get [m] (the Rust rule: the
        #: start's distance, v_max times the duration, six noise deviations, 1 m)
        self.reach = float(self._plant.reach())
        self.observation_space = _obs_space(self.reach)
        self.render_mode = render_mode
        self._done = True  # reset() first (gymnasium's order)
        self._terminated = self._warned = False

    def normalise(self, u: Any) -> np.ndarray:
        """A physical action [v, ω] in this environment's action units."""
        x: np.ndarray = np.asarray(u, dtype=np.float64).ravel()
        return np.asarray(x / self.limits) if self.normalized_actions else x

    def physical(self, a: Any) -> np.ndarray:
        """The physical action [v, ω] of an action in this environment's units, checked as a
        step checks it (Rust's one action check: two finite numbers inside the box)."""
        u = _core.physical_action(
            _action(a), str(self.settings["profile"]), self.normalized_actions
        )
        return np.asarray(u, dtype=np.float64)

    def _json(self, over: dict[str, Any]) -> str:
        s = {**_ACTOR, **self.settings, **over}
        return episode_settings(**s)

    def _overrides(
        self, seed: Optional[int], options: Optional[dict[str, Any]], rng: Any
    ) -> dict[str, Any]:
        """The settings a reset changes: ``options``' start and goal, and the noise seed (``seed``,
        else a draw of ``rng()``, the environment's ``np_random``, unless the settings fix it)."""
        over: dict[str, Any] = {}
        if options is not None and not isinstance(options, dict):
            raise InputError(f"options: must be a dict, got {type(options).__name__}")
        for k in ("start", "goal"):
            if options and k in options:
                over[k] = _pose(f"options.{k}", options[k])
        if options and set(options) - {"start", "goal"}:
            raise InputError(f"options: unknown keys {sorted(set(options) - {'start', 'goal'})}")
        if seed is not None:
            over["seed"] = int(seed)
        elif "seed" not in self.settings:
            over["seed"] = int(rng().integers(0, 2**63 - 1))
        return over

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode: ``seed`` seeds the plant's noise (and ``np_random``); ``options`` may
        give ``start`` and ``goal`` poses [x, y, θ]."""
        self._check_open()
        super().reset(seed=seed)
        over = self._overrides(seed, options, lambda: self.np_random)
        # the new start and goal are checked in Rust against this observation space's bound
        self._plant = _core.Plant(self._json(over), self.reach)
        self._done = self._terminated = self._warned = False
        return np.array(self._plant.observe()), {"state": np.array(self._plant.state())}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._check_open()
        if self._done:
            raise gymnasium.error.ResetNeeded(
                "TurtleBot3-v0: step() after the episode's duration was reached (truncated), or "
                "before the first reset(): call reset()"
            )
        if self._terminated and not self._warned:
            # the CLI's episodes run to their duration, so this one may too, but say so once
            warnings.warn(
                "TurtleBot3-v0: step() after terminated (the robot is within the tolerances): "
                "the episode goes on to its duration, as the CLI's episodes do; call reset() "
                "for a new one",
                stacklevel=2,
            )
            self._warned = True
        obs, reward, terminated, truncated, state, u = self._plant.step(
            _action(action), self.normalized_actions
        )
        self._terminated = self._terminated or terminated
        self._done = truncated
        return np.array(obs), reward, terminated, truncated, {
            "state": np.array(state),
            "action": np.array(u),
        }



class TurtleBot3VectorEnv(VectorEnv):
    """``num_envs`` model plants of ``TurtleBot3-v0`` (the same settings, keyword arguments as
    :class:`TurtleBot3Env`'s) stepped in one Rust call with the GIL released: the
    ``vector_entry_point`` of ``mpcrl/TurtleBot3-v0``.

    It is Gymnasium's ``SyncVectorEnv`` over the single environment, step for step: each plant
    has its own ``np_random``; ``reset(seed=s)`` seeds plant i with ``s + i`` (a list: one seed,
    or None, per plant); an autoreset draws the plant's next noise seed from its own
    ``np_random``, as a single environment's reset() does. ``autoreset_mode`` (declared in
    ``metadata["autoreset_mode"]``):

    - ``NEXT_STEP`` (default): the step after a plant's episode ended resets it instead of
      stepping (its action is not used; reward 0, not terminated, not truncated);
    - ``SAME_STEP``: a plant whose episode ends is reset in the same step; ``infos["final_obs"]``
      and ``infos["final_info"]`` (masked by ``_final_obs``, ``_final_info``) hold its last
      observation and step info.

    Every action of a step is checked (finite, in the box) before any plant moves: one bad
    action refuses the whole step, naming the plant."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: Optional[str] = None,
        normalized_actions: bool = True,
        autoreset_mode: Any = AutoresetMode.NEXT_STEP,
        **settings: Any,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise InputError(f"num_envs: must be a positive integer, got {num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise InputError(
                f"autoreset_mode: must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}"
            ) from None
        if mode == AutoresetMode.DISABLED:
            raise InputError("autoreset_mode: DISABLED is not offered; use NEXT_STEP or SAME_STEP")
        # the single environment of these settings: its spaces, limits and settings' JSON
        self._single = TurtleBot3Env(
            render_mode=render_mode, normalized_actions=normalized_actions, **settings
        )
        self._batch = _core.PlantBatch(int(num_envs))
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = render_mode
        self.normalized_actions = normalized_actions
        self.single_observation_space = self._single.observation_space
        self.single_action_space = self._single.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[Optional[np.random.Generator]] = [None] * self.num_envs
        self._ended = np.zeros(self.num_envs, dtype=np.bool_)
        self._started = False

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random()
        rng = self._rngs[i]
        assert rng is not None
        return rng

    def _reset_one(
        self, i: int, seed: Optional[int], options: Optional[dict[str, Any]]
    ) -> tuple[list[float], list[float]]:
        if seed is not None:
            self._rngs[i], _ = seeding.np_random(seed)
        over = self._single._overrides(seed, options, lambda: self._rng(i))
        obs, state = self._batch.reset_one(i, self._single._json(over), self._single.reach)
        return obs, state

    def _check_open(self) -> None:
        if self.closed:
            raise gymnasium.error.ClosedEnvironmentError(
                "TurtleBot3-v0 (vector): the environment is closed: make a new one"
            )

    def reset(
        self,
        *,
        seed: Optional[Union[int, list[Optional[int]]]] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets every plant: ``seed`` an int (plant i gets ``seed + i``), a list of one seed
        or None per plant, or None; ``options`` (``start``, ``goal``) apply to every plant."""
        self._check_open()
        n = self.num_envs
        if seed is None:
            seeds: list[Optional[int]] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        elif isinstance(seed, (list, tuple)) and len(seed) == n:
            seeds = [None if s is None else int(s) for s in seed]
        else:
            raise InputError(f"seed: must be an int, None, or a list of {n} seeds, got {seed!r}")
        obs = np.zeros((n, 3))
        state = np.zeros((n, 3))
        for i in range(n):
            obs[i], state[i] = self._reset_one(i, seeds[i], options)
        self._ended[:] = False
        self._started = True
        return obs, {"state": state, "_state": np.ones(n, dtype=np.bool_)}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        self._check_open()
        if not self._started:
            raise gymnasium.error.ResetNeeded("TurtleBot3-v0 (vector): step() before reset()")
        n = self.num_envs
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"actions: must be {n} actions [v, ω], got {actions!r}") from None
        if a.shape != (n, 2):
            raise InputError(f"actions: must have shape ({n}, 2), got {a.shape}")
        same = self.autoreset_mode == AutoresetMode.SAME_STEP
        stepping = np.ones(n, dtype=np.bool_) if same else ~self._ended
        o, r, te, tr, st, u = self._batch.step(
            a.ravel().tolist(), stepping.tolist(), self.normalized_actions
        )
        obs = np.asarray(o, dtype=np.float64).reshape(n, 3)
        rewards = np.asarray(r, dtype=np.float64)
        terminated = np.asarray(te, dtype=np.bool_)
        truncated = np.asarray(tr, dtype=np.bool_)
        state = np.asarray(st, dtype=np.float64).reshape(n, 3)
        applied = np.asarray(u, dtype=np.float64).reshape(n, 2)
        ended = terminated | truncated
        infos: dict[str, Any] = {}
        if same:
            resetting, stepped = ended, ~ended
            if ended.any():
                final_obs = np.full(n, None, dtype=object)
                for i in np.flatnonzero(ended):
                    final_obs[i] = obs[i].copy()
                infos["final_obs"], infos["_final_obs"] = final_obs, ended.copy()
                infos["final_info"] = {
                    "state": np.where(ended[:, None], state, 0.0),
                    "_state": ended.copy(),
                    "action": np.where(ended[:, None], applied, 0.0),
                    "_action": ended.copy(),
                }
                infos["_final_info"] = ended.copy()
        else:
            resetting, stepped = self._ended.copy(), stepping
        for i in np.flatnonzero(resetting):
            obs[i], state[i] = self._reset_one(int(i), None, None)
            if not same:
                rewards[i], terminated[i], truncated[i] = 0.0, False, False
        infos["state"], infos["_state"] = state, np.ones(n, dtype=np.bool_)
        if stepped.any():
            infos["action"] = np.where(stepped[:, None], applied, 0.0)
            infos["_action"] = stepped.copy()
        self._ended = np.zeros(n, dtype=np.bool_) if same else terminated | truncated
        return obs, rewards, terminated, truncated, infos


class ReplayEnv(_Closable):
    """A logged recording (a dataset path, or ``default`` for the embedded one) resampled to the
    control period: the observations are the logged poses in the goal frame, one per step,
    whatever the action (for offline RL); the reward is −ρ(χ)·δ of the logged pose and the given
    action; ``info["logged_action"]`` is what the robot was commanded; truncated at the end of
    the log, after which a step raises ``gymnasium.error.ResetNeeded``. The settings (goal,
    weights, dt, profile) are checked in Rust as an episode file's are."""

    metadata = {"render_modes": []}
    _name = "TurtleBot3Replay-v0"

    def __init__(
        self,
        dataset: str = "default",
        dt: float = 0.1,
        goal: tuple[float, float, float] = (0.0, 0.0, 0.0),
        weights: tuple[float, ...] = (1.0, 10.0, 1.0, 0.0, 0.0),
        profile: str = "paper",
        render_mode: Optional[str] = None,
    ):
        self._replay = _core.Replay(
            str(dataset), _number("dt", dt), _numbers("goal", goal), _numbers("weights", weights),
            str(profile),
        )
        t, poses, actions, self.action_source = self._replay.data()
        self.t = np.asarray(t, dtype=float)
        self.poses = np.asarray(poses, dtype=float)
        self.logged_actions = np.asarray(actions, dtype=float)
        goal_, weights_, self.dt, limits = self._replay.settings()
        self.goal = np.asarray(goal_)
        self.weights = np.asarray(weights_)
        self.action_space = _action_space(*limits)
        self.observation_space = _obs_space(float(np.abs(self.poses[:, :2]).max()) + 1.0)
        self.render_mode = render_mode
        self._started = False

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._check_open()
        super().reset(seed=seed)
        if options:
            raise InputError(f"options: a replay takes none, got {sorted(options)}")
        obs, t = self._replay.reset()
        self._started = True
        return _obs(obs), {"t": t}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._check_open()
        if not self._started or self._replay.ended():
            raise gymnasium.error.ResetNeeded(
                "TurtleBot3Replay-v0: step() after the log ended (truncated), or before the "
                "first reset(): call reset()"
            )
        obs, reward, truncated, t, logged = self._replay.step(_action(action))
        info = {"t": t, "logged_action": np.asarray(logged)}
        return _obs(obs), reward, False, truncated, info



def _number(what: str, v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"{what}: must be a number, got {v!r}") from None


def _numbers(what: str, v: Any) -> list[float]:
    try:
        return [float(x) for x in np.asarray(v, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise InputError(f"{what}: must be a list of numbers, got {v!r}") from None


gymnasium.register(
    id="mpcrl/TurtleBot3-v0",
    entry_point=TurtleBot3Env,
    vector_entry_point=TurtleBot3VectorEnv,
)
gymnasium.register(id="mpcrl/TurtleBot3Replay-v0", entry_point="mpcrl.gym:ReplayEnv")
