"""Speed of the Python route, in one run: steps per second of ``mpcrl/TurtleBot3-v0`` against
gymnasium's own ``CartPole-v1`` (pure Python); the vector environment (one Rust call per step)
against gymnasium's ``SyncVectorEnv`` over the single environment at n = 1, 16, 256; the
throughput of ``mpcrl.solve_batch`` at 1 and 2 threads against a Python loop over
``mpcrl.solve``; the Minari export rate (when minari is installed); and the wall time of
``Controller.act`` against the Rust step time it reports, fitted as act = slope · Rust step + a
fixed overhead (the boundary's conversions) over five controllers and horizons.

    python python/benches/speed.py [--steps 20000] [--acts 300] [--out FILE]

Prints Markdown tables and, with ``--out``, writes them to FILE through a temporary file renamed
over it (README and docs/python.md quote ``reports/reference/python/speed.md``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import mpcrl
import mpcrl.gym  # noqa: F401  (registers the environments)


def steps_per_second(env_id: str, n: int, rounds: int = 5) -> float:
    """The median over `rounds` of n random steps' rate, resetting when an episode ends."""
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(n)]
    rates = []
    for _ in range(rounds):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def vector_steps_per_second(mode: str, n: int, steps: int, rounds: int = 3) -> float:
    """The median over `rounds` of environment steps per second of `n` environments vectorised
    by `mode` (``vector_entry_point``: the Rust batch; ``sync``: SyncVectorEnv), about `steps`
    environment steps a round (at least 20 batched steps)."""
    env = gymnasium.make_vec("mpcrl/TurtleBot3-v0", num_envs=n, vectorization_mode=mode)
    env.action_space.seed(0)
    k = max(20, steps // n)
    actions = [env.action_space.sample() for _ in range(k)]
    rates = []
    for _ in range(rounds):
        env.reset(seed=0)
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        rates.append(n * k / (time.perf_counter() - t0))
    env.close()
    return statistics.median(rates)


def problems(count: int) -> list[dict[str, Any]]:
    """`count` actor problems: examples/problems/mpc_n12.json from starts on a circle."""
    base = json.loads(
        (Path(__file__).resolve().parents[2] / "examples/problems/mpc_n12.json").read_text()
    )
    out = []
    for i in range(count):
        a = 2 * np.pi * i / count
        out.append({**base, "state": [2.0 * np.cos(a), 2.0 * np.sin(a), a - np.pi]})
    return out


def batch_rates(count: int, rounds: int = 3) -> dict[str, float]:
    """Problems solved per second (sqp, median of `rounds`): a loop over mpcrl.solve, and
    mpcrl.solve_batch at 1 and 2 threads."""
    ps = problems(count)
    out: dict[str, list[float]] = {"loop": [], "batch-1": [], "batch-2": []}
    for _ in range(rounds):
        t0 = time.perf_counter()
        for p in ps:
            mpcrl.solve(p)
        out["loop"].append(count / (time.perf_counter() - t0))
        for t in (1, 2):
            t0 = time.perf_counter()
            mpcrl.solve_batch(ps, threads=t)
            out[f"batch-{t}"].append(count / (time.perf_counter() - t0))
    return {k: statistics.median(v) for k, v in out.items()}


def minari_rate(rounds: int = 3) -> float | None:
    """Steps per second of mpcrl.minari.export of the embedded recording (None without minari)."""
    if importlib.util.find_spec("minari") is None:
        return None
    import mpcrl.minari

    rates: list[float] = []
    with tempfile.TemporaryDirectory() as d:
        os.environ["MINARI_DATASETS_PATH"] = d
        for i in range(rounds):
            t0 = time.perf_counter()
            ds = mpcrl.minari.export(f"bench/embedded-v{i}")
            rates.append(float(ds.total_steps) / (time.perf_counter() - t0))
    return statistics.median(rates)


def controller_times(controller: str, n: int, acts: int) -> tuple[list[float], list[float]]:
    """Wall times of Controller.act and the Rust step times it reports, over `acts` steps of an
    episode at N = n (sqp), both in seconds."""
    env = gymnasium.make("mpcrl/TurtleBot3-v0", duration=acts * 0.1, normalized_actions=False)
    ctl = mpcrl.Controller(controller, backend="sqp", horizon_steps=n, pred_step=0.1, dt=0.1)
    obs, _ = env.reset(seed=0)
    walls, steps = [], []
    for _ in range(acts):
        t0 = time.perf_counter()
        a = ctl.act(obs)
        walls.append(time.perf_counter() - t0)
        steps.append(ctl.last["step_time_s"])
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset()
            ctl.reset()
    return walls, steps


def fit(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """Least-squares slope and intercept of ys against xs."""
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    slope = sxy / sxx
    return slope, my - slope * mx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--acts", type=int, default=300)
    ap.add_argument("--out", help="also write the tables to this Markdown file")
    a = ap.parse_args()
    lines: list[str] = []
    out = lines.append
    # alternate the two environments so that a burst of load falls on both
    ours, cart = [], []
    for _ in range(3):
        ours.append(steps_per_second("mpcrl/TurtleBot3-v0", a.steps))
        cart.append(steps_per_second("CartPole-v1", a.steps))
    o, c = statistics.median(ours), statistics.median(cart)
    out(f"| environment | steps/s (median of 3 × 5 rounds of {a.steps:,} random steps) |")
    out("|---|---|")
    out(f"| mpcrl/TurtleBot3-v0 | {o:,.0f} |")
    out(f"| CartPole-v1 (gymnasium, pure Python) | {c:,.0f} |")
    out(f"| ratio | {o / c:.2f}× |")
    out("")
    out("| vector environment, n | Rust batch [steps/s] | SyncVectorEnv [steps/s] | ratio |")
    out("|---|---|---|---|")
    for n in (1, 16, 256):
        rb, sv = [], []
        for _ in range(3):
            rb.append(vector_steps_per_second("vector_entry_point", n, a.steps))
            sv.append(vector_steps_per_second("sync", n, a.steps))
        r_, s_ = statistics.median(rb), statistics.median(sv)
        out(f"| {n} | {r_:,.0f} | {s_:,.0f} | {r_ / s_:.2f}× |")
    out("")
    b = batch_rates(64)
    out("| 64 actor problems (MPC N = 12, sqp) | problems/s | against the loop |")
    out("|---|---|---|")
    out(f"| Python loop over mpcrl.solve | {b['loop']:,.0f} | 1.00× |")
    for t in (1, 2):
        out(f"| mpcrl.solve_batch, {t} thread(s) | {b[f'batch-{t}']:,.0f} | {b[f'batch-{t}'] / b['loop']:.2f}× |")
    out("")
    out(
        f"solve_batch: 64 problems at 2 threads {b['batch-2'] / b['loop']:.2f}× a Python loop over "
        f"mpcrl.solve, at 1 thread {b['batch-1'] / b['loop']:.2f}×."
    )
    m = minari_rate()
    out("")
    out(
        "Minari export of the embedded recording: "
        + ("minari not installed." if m is None else f"{m:,.0f} steps/s.")
    )
    out("")
    # Controller.act against the Rust step over horizons whose cost spans an order of magnitude:
    # wall = slope · rust + overhead, fitted on the per-configuration medians
    rows, xs, ys = [], [], []
    for controller, n in [("mpc", 4), ("mpc", 12), ("rql", 12), ("mpc", 24), ("sql", 24)]:
        walls, steps = controller_times(controller, n, a.acts)
        w, r = statistics.median(walls), statistics.median(steps)
        rows.append((controller, n, w, r))
        xs.append(r)
        ys.append(w)
    slope, overhead = fit(xs, ys)
    out(f"| Controller.act (sqp, median of {a.acts} steps) | act [µs] | Rust step [µs] | act ÷ (Rust step + overhead) |")
    out("|---|---|---|---|")
    for controller, n, w, r in rows:
        out(f"| {controller.upper()} N = {n} | {w * 1e6:.1f} | {r * 1e6:.1f} | {w / (r + overhead):.3f} |")
    out("")
    out(f"Fit act = slope · Rust step + overhead: slope {slope:.3f}, fixed overhead {overhead * 1e6:.1f} µs.")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if a.out:
        tmp = f"{a.out}.tmp-{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, a.out)


if __name__ == "__main__":
    np.seterr(all="raise")
    main()
