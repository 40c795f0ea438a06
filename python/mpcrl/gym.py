"""Gymnasium environments of the TurtleBot3; importing this module registers
``mpcrl/TurtleBot3-v0`` (the model plant) and ``mpcrl/TurtleBot3Replay-v0`` (a logged recording).

``TurtleBot3-v0`` runs the harness's model plant (exact unicycle step, seeded measurement noise,
the actuator's delay, lags and gains) with a profile's limits, in the goal frame:

- observation: the observed pose [x, y, θ] in the goal frame (θ in [−π, π]; x and y within the
  start's distance to the goal plus v_max times the duration plus 1 m, which no episode leaves);
- action: [v, ω] as a share of the profile's box, in [−1, 1]² (gymnasium's checker asks for a
  normalised box): the plant applies (a₀·v_max, a₁·ω_max); ``normalized_actions=False`` takes
  [v, ω] in m/s and rad/s inside the profile's box instead; ``env.unwrapped.normalise(u)`` turns
  a physical action (a :class:`mpcrl.Controller`'s) into the first form. An action outside the
  box, or not finite, is refused by name and never reaches the plant;
- reward: −ρ(χ)·δ, the running cost of the true state before the step and the action, χᵀRχ with
  the settings' diagonal weights R, times the control period δ;
- terminated: the true state within the stabilisation tolerances (5 cm, 0.1 rad);
- truncated: the episode's duration reached.

Vectorised: ``gymnasium.make_vec("mpcrl/TurtleBot3-v0", num_envs=K, vectorization_mode="sync")``
runs K starts at once.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import gymnasium
import numpy as np
from gymnasium import spaces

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


class TurtleBot3Env(gymnasium.Env):
    """The model plant of an episode of the given settings (those of an episode file: start,
    goal, duration, dt, weights, profile, noise_std, actuator_lag or plant, seed)."""

    metadata = {"render_modes": []}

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
        self.reach = self._reach(self.settings.get("start"))
        self.observation_space = _obs_space(self.reach)
        self.render_mode = render_mode

    def _reach(self, start: Any) -> float:
        """How far from the goal an episode from `start` can get (observation noise included)."""
        g = np.asarray(self.settings.get("goal", [0.0, 0.0, 0.0]), dtype=float)
        s = np.asarray(start if start is not None else g, dtype=float)
        return float(math.hypot(*(s[:2] - g[:2])) + self.limits[0] * self.dt * self.max_steps + 1.0)

    def normalise(self, u: Any) -> np.ndarray:
        """A physical action [v, ω] in this environment's action units."""
        u = np.asarray(u, dtype=np.float64).ravel()
        return u / self.limits if self.normalized_actions else u

    def physical(self, a: Any) -> np.ndarray:
        """The physical action [v, ω] of an action in this environment's units."""
        a = np.asarray(a, dtype=np.float64).ravel()
        if self.normalized_actions:
            if a.shape == (2,) and np.all(np.isfinite(a)) and np.any(np.abs(a) > 1.0):
                raise InputError(f"action: {a.tolist()} is outside the normalised box [-1, 1]²")
            return a * self.limits if a.shape == (2,) else a
        return a

    def _json(self, over: dict[str, Any]) -> str:
        s = {**_ACTOR, **self.settings, **over}
        return episode_settings(**s)

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode: ``seed`` seeds the plant's noise (and ``np_random``); ``options`` may
        give ``start`` and ``goal`` poses [x, y, θ]."""
        super().reset(seed=seed)
        over: dict[str, Any] = {}
        for k in ("start", "goal"):
            if options and k in options:
                over[k] = [float(x) for x in np.asarray(options[k], dtype=float).ravel()]
        if options and set(options) - {"start", "goal"}:
            raise InputError(f"options: unknown keys {sorted(set(options) - {'start', 'goal'})}")
        start = over.get("start", self.settings.get("start"))
        if start is not None and self._reach(start) > self.reach:
            raise InputError(
                f"options.start: {start} is farther from the goal than this environment's "
                f"observation space allows (make it with that start)"
            )
        if seed is not None:
            over["seed"] = int(seed)
        elif "seed" not in self.settings:
            over["seed"] = int(self.np_random.integers(0, 2**63 - 1))
        self._plant = _core.Plant(self._json(over))
        return np.array(self._plant.observe()), {"state": np.array(self._plant.state())}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = action.ravel().tolist() if isinstance(action, np.ndarray) else action
        obs, reward, terminated, truncated, state, u = self._plant.step(a, self.normalized_actions)
        return np.array(obs), reward, terminated, truncated, {
            "state": np.array(state),
            "action": np.array(u),
        }


class ReplayEnv(gymnasium.Env):
    """A logged recording (a dataset path, or ``default`` for the embedded one) resampled to the
    control period: the observations are the logged poses in the goal frame, one per step,
    whatever the action (for offline RL); the reward is −ρ(χ)·δ of the logged pose and the given
    action; ``info["logged_action"]`` is what the robot was commanded; truncated at the end of
    the log."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        dataset: str = "default",
        dt: float = 0.1,
        goal: tuple[float, float, float] = (0.0, 0.0, 0.0),
        weights: tuple[float, ...] = (1.0, 10.0, 1.0, 0.0, 0.0),
        profile: str = "paper",
        render_mode: Optional[str] = None,
    ):
        self.t, poses, actions, self.action_source = _core.load_trajectory(str(dataset), dt)
        if len(poses) < 2:
            raise InputError(f"{dataset}: fewer than two samples at dt = {dt} s")
        g = np.asarray(goal, dtype=float)
        p = np.asarray(poses, dtype=float)
        c, s = math.cos(g[2]), math.sin(g[2])
        dx, dy = p[:, 0] - g[0], p[:, 1] - g[1]
        th = np.mod(p[:, 2] - g[2] + math.pi, 2 * math.pi) - math.pi
        self.poses = np.stack([c * dx + s * dy, -s * dx + c * dy, th], axis=1)
        self.logged_actions = np.asarray(actions, dtype=float)
        self.weights = np.asarray(weights, dtype=float)
        self.dt = float(dt)
        plant = _core.Plant(episode_settings(**_ACTOR, profile=profile, start=[0.0, 0.0, 0.0]))
        self.action_space = _action_space(*plant.limits())
        self.observation_space = _obs_space(float(np.abs(self.poses[:, :2]).max()) + 1.0)
        self.render_mode = render_mode
        self._k = 0

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._k = 0
        return _obs(self.poses[0].copy()), {"t": self.t[0]}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).ravel()
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise InputError(f"action: must be two finite numbers, got {a.tolist()}")
        if not self.action_space.contains(a):
            raise InputError(f"action: {a.tolist()} is outside the profile's limits")
        chi = np.concatenate([self.poses[self._k], a])
        reward = -float(np.dot(self.weights, chi * chi)) * self.dt
        info = {"t": self.t[self._k], "logged_action": self.logged_actions[self._k]}
        self._k += 1
        truncated = self._k >= len(self.poses) - 1
        return _obs(self.poses[self._k].copy()), reward, False, truncated, info


gymnasium.register(id="mpcrl/TurtleBot3-v0", entry_point=TurtleBot3Env)
gymnasium.register(id="mpcrl/TurtleBot3Replay-v0", entry_point=ReplayEnv)
