"""mpcrl from Python: solve an actor problem, run the MPC/RQL/SQL actors as a controller, step
the TurtleBot3 model plant as a Gymnasium environment (``import mpcrl.gym``), read reports as
pandas frames.

Every call goes to the Rust harness (``mpcrl._core``); the numbers are the CLI's. Bad input
raises :class:`InputError` (a ``ValueError``) or ``FileNotFoundError`` with the CLI's message.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from . import _core
from ._core import InputError
from .reports import read_report

__all__ = [
    "InputError",
    "SolveResult",
    "Controller",
    "solve",
    "read_report",
    "backends",
    "episode_settings",
]

#: The most solves one call may repeat (as the CLI's ``--repeat``; Rust checks it too).
MAX_REPEAT = 100_000

#: The harness's default stationarity tolerance of verification (the scale-invariant measure;
#: a tolerance must lie in (0, 1e-2]).
DEFAULT_TOL = 1e-6


def backends() -> list[str]:
    """The registered backends' names."""
    return list(_core.backends())


@dataclass(frozen=True)
class SolveResult:
    """One solve, as ``mpcrl solve --json`` reports it."""

    actions: np.ndarray
    """The N actions (v, ω), shape (N, 2)."""
    objective: float
    """The objective the harness evaluated at the returned actions."""
    status: str
    """The backend's claimed status (``converged``, ``iteration-limit``, …)."""
    status_detail: str
    verified: bool
    """The harness's verdict: finite, in bounds, objective re-evaluated, stationary."""
    stationary: bool
    in_bounds: bool
    projected_gradient: float
    """The projected gradient's size at the actions (unscaled, for reference)."""
    stationarity: float
    """The harness's scale-invariant stationarity measure (the test: at most the tolerance)."""
    stationarity_tol: float
    iterations: int
    solve_time_s: float
    backend: str
    controller: str
    horizon_steps: int
    raw: dict = field(repr=False)
    """The whole JSON of ``mpcrl solve --json``."""


def _nonfinite(v: Any, at: str) -> Optional[str]:
    """Where in `v` (a setting's value: a number, or nested lists and dicts) a non-finite
    number is, as ``name[i]`` or ``name.key``; None when there is none."""
    if isinstance(v, float) and not math.isfinite(v):
        return at
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            found = _nonfinite(x, f"{at}[{i}]")
            if found:
                return found
    if isinstance(v, Mapping):
        for k, x in v.items():
            found = _nonfinite(x, f"{at}.{k}" if at else str(k))
            if found:
                return found
    return None


def _problem_args(problem: Union[str, os.PathLike, Mapping[str, Any]]) -> dict:
    if isinstance(problem, (str, os.PathLike)):
        return {"path": os.fspath(problem)}
    if isinstance(problem, Mapping):
        bad = _nonfinite(dict(problem), "")
        if bad:
            raise InputError(f"<problem>: {bad}: is not a finite number")
        try:
            text = json.dumps(dict(problem), allow_nan=False)
        except (TypeError, ValueError) as e:
            raise InputError(f"<problem>: not a JSON-compatible problem: {e}") from None
        return {"text": text, "origin": "<problem>"}
    raise TypeError("problem must be a path or a dict of the problem-file form")


def solve(
    problem: Union[str, os.PathLike, Mapping[str, Any]],
    backend: str = "sqp",
    tol: Optional[float] = None,
    warm_start: Optional[Sequence[float]] = None,
    repeat: int = 1,
) -> SolveResult:
    """Solves one actor problem (a problem file's path, or its form as a dict) with ``backend``
    from ``warm_start`` (the 2N actions, or N pairs; default zeros), judged by the harness at
    stationarity ``tol`` (default 1e-6, at most 1e-2). The GIL is released while solving."""
    args = _problem_args(problem)
    x0 = None
    if warm_start is not None:
        try:
            x0 = [float(v) for v in np.asarray(warm_start, dtype=float).ravel()]
        except (TypeError, ValueError):
            raise InputError(f"warm_start: must be 2N numbers, got {warm_start!r}") from None
    if isinstance(repeat, bool) or not isinstance(repeat, int) or not 1 <= repeat <= MAX_REPEAT:
        raise InputError(f"repeat: must be an integer in 1 ..= {MAX_REPEAT}, got {repeat!r}")
    out = json.loads(
        _core.solve(
            backend,
            DEFAULT_TOL if tol is None else float(tol),
            repeat,
            warm_start=x0,
            **args,
        )
    )
    v = out.get("verification") or {}
    return SolveResult(
        actions=np.asarray(out["actions"], dtype=float).reshape(-1, 2),
        objective=float(out["objective"]),
        status=out["status"],
        status_detail=out["status_detail"],
        verified=bool(out["verified"]),
        stationary=bool(v.get("stationary", False)),
        in_bounds=bool(v.get("in_bounds", False)),
        projected_gradient=float(out["projected_gradient"]),
        stationarity=float(out["stationarity"]),
        stationarity_tol=float(out["stationarity_tol"]),
        iterations=int(out["iterations"]),
        solve_time_s=float(out["solve_time_s"]),
        backend=out["backend"],
        controller=out["controller"],
        horizon_steps=int(out["horizon_steps"]),
        raw=out,
    )


#: Python names accepted beside the episode file's own field names.
_ALIASES = {"horizon_s": "horizon"}


def episode_settings(**settings: Any) -> str:
    """The JSON of an episode's settings from keyword arguments: the fields of an episode file
    (``controller``, ``backend``, ``horizon`` or ``horizon_s``, ``horizon_steps``, ``dt``,
    ``pred_step``, ``weights``, ``gamma``, ``start``, ``goal``, ``duration``, ``profile``,
    ``seed``, ``noise_std``, ``actuator_lag``, ``critic_*``, …); ``None`` values are left out."""
    out = {}
    for k, v in settings.items():
        if v is None:
            continue
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, tuple):
            v = list(v)
        bad = _nonfinite(v, k)
        if bad:
            raise InputError(f"{bad}: is not a finite number")
        out[_ALIASES.get(k, k)] = v
    try:
        return json.dumps(out, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise InputError(f"settings: {e}") from None


class Controller:
    """The MPC, RQL or SQL actor as a stateful controller, exactly as an episode runs it: each
    :meth:`act` solves from the observation (warm-started by shifting the previous solution; RQL
    and SQL update their critic online), and :meth:`reset` starts a new episode.

    Settings are the episode file's fields, e.g.
    ``Controller("rql", backend="sqp", horizon_s=1.2, dt=0.1, pred_step=0.1)``.

    A controller may be used from any thread; calls from several threads at once take turns
    (one lock, held without the GIL while solving), and ``last`` is the latest call's."""

    def __init__(self, controller: str = "rql", backend: str = "sqp", **settings: Any):
        self.settings = dict(controller=controller, backend=backend, **settings)
        self._core = _core.Controller(episode_settings(**self.settings))
        self.last: dict = {}

    def act(self, obs: Sequence[float]) -> np.ndarray:
        """The action (v, ω) for an observation [x, y, θ] in the goal frame."""
        try:
            o = np.asarray(obs, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError(f"obs: must be three numbers [x, y, θ], got {obs!r}") from None
        v, w, status, verified, time_s, fallback, step_s = self._core.act([float(x) for x in o])
        self.last = {
            "status": status,
            "verified": verified,
            "solve_time_s": time_s,
            "step_time_s": step_s,
            "fallback": fallback,
        }
        return np.array([v, w])

    def reset(self) -> None:
        """A new episode: the initial critic, nothing to warm-start from."""
        self._core.reset()
        self.last = {}

    @property
    def critic_weights(self) -> np.ndarray:
        """The critic's weights now (RQL/SQL; empty for MPC)."""
        return np.asarray(self._core.critic_weights(), dtype=float)

    def __call__(self, obs: Sequence[float]) -> np.ndarray:
        return self.act(obs)
