"""Speed of the Python route, in one run: steps per second of ``mpcrl/TurtleBot3-v0`` against
gymnasium's own ``CartPole-v1`` (pure Python), and the wall time of ``Controller.act`` against
the Rust solve time it reports (the rest is the boundary's fixed overhead).

    python python/benches/speed.py [--steps 20000] [--acts 300]

Prints a Markdown table (README quotes it).
"""

from __future__ import annotations

import argparse
import statistics
import time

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


def controller_overhead(acts: int) -> tuple[float, float]:
    """Median wall time of Controller.act and median Rust solve time over `acts` steps of an MPC
    episode at N = 12 (sqp), both in seconds."""
    env = gymnasium.make("mpcrl/TurtleBot3-v0", duration=acts * 0.1)
    ctl = mpcrl.Controller("mpc", backend="sqp", horizon_steps=12, pred_step=0.1, dt=0.1)
    obs, _ = env.reset(seed=0)
    walls, solves = [], []
    for _ in range(acts):
        t0 = time.perf_counter()
        a = ctl.act(obs)
        walls.append(time.perf_counter() - t0)
        solves.append(ctl.last["solve_time_s"])
        obs, _, _, trunc, _ = env.step(a)
        if trunc:
            break
    return statistics.median(walls), statistics.median(solves)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--acts", type=int, default=300)
    a = ap.parse_args()
    # alternate the two environments so that a burst of load falls on both
    ours, cart = [], []
    for _ in range(3):
        ours.append(steps_per_second("mpcrl/TurtleBot3-v0", a.steps))
        cart.append(steps_per_second("CartPole-v1", a.steps))
    o, c = statistics.median(ours), statistics.median(cart)
    wall, solve = controller_overhead(a.acts)
    print("| what | measured | against | ratio |")
    print("|---|---|---|---|")
    print(f"| env.step, TurtleBot3-v0 | {o:,.0f} steps/s | CartPole-v1 {c:,.0f} steps/s | {o / c:.2f}× |")
    print(
        f"| Controller.act, MPC N = 12, sqp (median of {a.acts}) | {wall * 1e6:.1f} µs | "
        f"Rust solve {solve * 1e6:.1f} µs | overhead {(wall - solve) * 1e6:.1f} µs |"
    )


if __name__ == "__main__":
    np.seterr(all="raise")
    main()
