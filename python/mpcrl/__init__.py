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
    "solve_batch",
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
    raw: dict[str, Any] = field(repr=False)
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


def _problem_args(problem: Union[str, os.PathLike[str], Mapping[str, Any]]) -> dict[str, Any]:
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
    problem: Union[str, os.PathLike[str], Mapping[str, Any]],
    backend: str = "sqp",
    tol: Optional[float] = None,
    warm_start: Optional[Sequence[float]] = None,
    repeat: int = 1,
) -> SolveResult:
    """Solves one actor problem (a problem file's path, or its form as a dict) with ``backend``
    from ``warm_start`` (the 2N actions, or N pairs; default zeros), judged by the harness at
    stationarity ``tol`` (default 1e-6, at most 1e-2). The GIL is released while solving."""
    args = _problem_args(problem)
    x0 = _warm_start("warm_start", warm_start)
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
    return _result(out)


def _warm_start(what: str, warm_start: Optional[Sequence[float]]) -> Optional[list[float]]:
    if warm_start is None:
        return None
    try:
        return [float(v) for v in np.asarray(warm_start, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise InputError(f"{what}: must be 2N numbers, got {warm_start!r}") from None


def _threads(threads: Optional[int]) -> Optional[int]:
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InputError(f"threads: must be a positive integer, got {threads!r}")
    return threads


def solve_batch(
    problems: Sequence[Union[str, os.PathLike[str], Mapping[str, Any]]],
    backend: str = "sqp",
    tol: Optional[float] = None,
    warm_starts: Optional[Sequence[Optional[Sequence[float]]]] = None,
    threads: Optional[int] = None,
) -> list[SolveResult]:
    """Solves many actor problems (paths or dicts, as :func:`solve` takes) with ``backend`` on
    ``threads`` Rust threads (default: one per core) with the GIL released; each result equals
    :func:`solve` of that problem (the times aside). ``warm_starts[i]`` is problem i's (default
    zeros). The first bad problem refuses the batch, named ``problems[i]``."""
    texts = []
    for i, p in enumerate(problems):
        if isinstance(p, (str, os.PathLike)):
            try:
                with open(os.fspath(p), encoding="utf-8") as f:
                    texts.append(f.read())
            except OSError as e:
                raise FileNotFoundError(f"problems[{i}]: {os.fspath(p)}: {e.strerror}") from None
        else:
            args = _problem_args(p)
            texts.append(args["text"])
    x0 = None
    if warm_starts is not None:
        if len(warm_starts) != len(texts):
            raise InputError(f"warm_starts: {len(warm_starts)} for {len(texts)} problems")
        x0 = [_warm_start(f"warm_starts[{i}]", w) for i, w in enumerate(warm_starts)]
    out = _core.solve_batch(
        backend,
        DEFAULT_TOL if tol is None else float(tol),
        texts,
        warm_starts=x0,
        threads=_threads(threads),
    )
    return [_result(json.loads(o)) for o in out]


def _result(out: dict[str, Any]) -> SolveResult:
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
        self.last: dict[str, Any] = {}
        self.last_batch: list[dict[str, Any]] = []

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

    def act_batch(self, obs: Any, threads: Optional[int] = None) -> np.ndarray:
        """The actions, shape (n, 2), for n observations [x, y, θ] (shape (n, 3)): each from
        its own actor of these settings (made at the first call; warm-started from its own
        previous solve, learning its own critic), as n controllers acting one by one would
        give, solved on ``threads`` Rust threads (default: one per core) with the GIL released.
        ``last_batch`` holds what each solve was. :meth:`reset` drops the batch."""
        try:
            o = np.asarray(obs, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"obs: must be n observations [x, y, θ], got {obs!r}") from None
        if o.ndim != 2 or o.shape[1] != 3:
            raise InputError(f"obs: must have shape (n, 3), got {o.shape}")
        out = self._core.act_batch(o.ravel().tolist(), threads=_threads(threads))
        self.last_batch = [
            {
                "status": status,
                "verified": verified,
                "solve_time_s": time_s,
                "step_time_s": step_s,
                "fallback": fallback,
            }
            for (_v, _w, status, verified, time_s, fallback, step_s) in out
        ]
        return np.array([[v, w] for (v, w, *_rest) in out], dtype=float).reshape(-1, 2)

    def reset(self) -> None:
        """A new episode: the initial critic, nothing to warm-start from (the batch of
        :meth:`act_batch` too)."""
        self._core.reset()
        self.last = {}
        self.last_batch = []

    @property
    def critic_weights(self) -> np.ndarray:
        """The critic's weights now (RQL/SQL; empty for MPC)."""
        return np.asarray(self._core.critic_weights(), dtype=float)

    def __call__(self, obs: Sequence[float]) -> np.ndarray:
        return self.act(obs)
