"""The fine-step oracle: the 1.2 s horizon at N = 12, 24, 48, 60, 96, 120 (h = 1.2/N), solved by
IPOPT the way ../shared/oracle/README.md describes (CasADi, exact Hessian, single shooting over the
2N actions, tol 1e-10, no bound relaxation, 8 initial guesses: zeros, rcognita's action_min/10 and
6 seeded random points; near-active actions snapped onto their bounds when that does not raise the
objective), and timed cold from zero (median of REPEAT solves) in the same run.

Usage: fine_cases.py OUT.json [REPEAT]. Writes the cases.json form (`problem`, `best_objective`,
`best_actions`, `distinct_local_objectives`, `ipopt_wall_median_s`) through a temp file renamed
over OUT; progress on stderr.
"""
import json
import math
import os
import random
import sys
import time

import casadi as ca

from ipopt_cases import objective

NS = [12, 24, 48, 60, 96, 120]
HORIZON = 1.2
STARTS = [[-2.0, -2.0, 0.0], [2.0, -2.0, math.pi / 2], [-2.0, 2.0, -math.pi / 2], [2.0, 2.0, math.pi], [0.5, 0.3, 1.0]]
THETA = [2.0, 0.0, 0.0, 1.6, 0.0, 12.0, 2.4, -0.6, 0.0, 1.5, 0.0, 0.2, 0.5, 0.0, 0.05]
V_MAX, OMEGA_MAX = 0.22, 2.48


def problem(controller, n, state):
    p = {"controller": controller, "state": state, "goal": [0.0, 0.0, 0.0], "horizon_steps": n,
         "pred_step": HORIZON / n, "weights": [1.0, 10.0, 1.0, 0.0, 0.0], "gamma": 1.0,
         "v_max": V_MAX, "omega_max": OMEGA_MAX}
    if controller != "mpc":
        p["critic"] = {"features": "quadratic", "theta": THETA}
    return p


def solve_case(p, repeat, seed):
    n = p["horizon_steps"]
    u = ca.SX.sym("u", 2 * n)
    J, _ = objective(p, [u[j] for j in range(2 * n)])
    f = ca.Function("f", [u], [J])
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-10, "ipopt.bound_relax_factor": 0.0, "ipopt.sb": "yes",
            "ipopt.max_iter": 3000}
    solver = ca.nlpsol("s", "ipopt", {"x": u, "f": J}, opts)
    lb = [-V_MAX, -OMEGA_MAX] * n
    ub = [-v for v in lb]
    rng = random.Random(seed)
    guesses = [[0.0] * (2 * n), [v / 10 for v in lb]]
    guesses += [[rng.uniform(lo, hi) for lo, hi in zip(lb, ub)] for _ in range(6)]
    best, best_x, found = math.inf, None, []
    for g in guesses:
        r = solver(x0=g, lbx=lb, ubx=ub)
        x = [float(v) for v in r["x"].full().flatten()]
        # snap near-active actions onto their bounds when that does not raise the objective
        snapped = [hi if hi - v < 1e-7 else lo if v - lo < 1e-7 else v for v, lo, hi in zip(x, lb, ub)]
        fx, fs = float(f(x)), float(f(snapped))
        if fs <= fx:
            x, fx = snapped, fs
        found.append(fx)
        if fx < best:
            best, best_x = fx, x
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        solver(x0=[0.0] * (2 * n), lbx=lb, ubx=ub)
        times.append(time.perf_counter() - t0)
    times.sort()
    distinct = sorted({round(v, 9) for v in found})
    return best, best_x, distinct, times[len(times) // 2]


def main():
    out = sys.argv[1]
    repeat = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    cases = []
    for n in NS:
        for controller in ["mpc", "rql", "sql"]:
            for i, state in enumerate(STARTS):
                p = problem(controller, n, state)
                best, x, distinct, wall = solve_case(p, repeat, seed=1000 * n + 10 * i + len(controller))
                cases.append({"source": f"fine {controller} N={n} start {i}", "problem": p, "best_objective": best,
                              "best_actions": [x[2 * k:2 * k + 2] for k in range(n)],
                              "distinct_local_objectives": distinct, "ipopt_wall_median_s": wall})
                print(f"{controller} N={n} start {i}: {best:.9f} ({len(distinct)} local), IPOPT cold {wall * 1e3:.2f} ms", file=sys.stderr)
    doc = {"about": f"IPOPT (CasADi {ca.__version__}, exact Hessian, tol 1e-10, 8 starts) optima of the 1.2 s horizon at "
                    f"N = {NS} (h = 1.2/N), written by benches/peers/fine_cases.py; ipopt_wall_median_s: cold from zero, "
                    f"median of {repeat}, measured in this run",
           "cases": cases}
    tmp = out + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(doc, fh, indent=1)
    os.replace(tmp, out)


if __name__ == "__main__":
    main()
