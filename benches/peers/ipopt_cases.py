"""Times IPOPT (through CasADi) on the actor problems of an oracle-cases file, cold from zero.

The same NLP as mpcrl's: single shooting over the 2N actions, Euler prediction, the objectives of
../shared/oracle/README.md, exact Hessian, tol 1e-10, no bound relaxation (the oracle's settings). Only the solve is
timed (the nlpsol object is built once per case). Prints JSON {"case index": median seconds}.
"""
import json
import math
import sys
import time

import casadi as ca


def objective(p, u):
    ctl, n, h = p["controller"], p["horizon_steps"] if "horizon_steps" in p else round(p["horizon"] / p["pred_step"]), p["pred_step"]
    gx, gy, gt = p["goal"]
    dx, dy = p["state"][0] - gx, p["state"][1] - gy
    x = [math.cos(gt) * dx + math.sin(gt) * dy, -math.sin(gt) * dx + math.cos(gt) * dy, p["state"][2] - gt]
    w, gamma = p["weights"], p.get("gamma", 1.0)
    theta = p.get("critic", {}).get("theta")
    J = 0
    for k in range(n):
        v, om = u[2 * k], u[2 * k + 1]
        chi = [x[0], x[1], x[2], v, om]
        rho = sum(w[i] * chi[i] ** 2 for i in range(5))
        if theta is not None:
            phi = [chi[i] * chi[j] for i in range(5) for j in range(i, 5)]
            q = sum(t * f for t, f in zip(theta, phi))
        if ctl == "mpc" or (ctl == "rql" and k < n - 1):
            J += gamma ** k * rho
        else:
            J += q
        x = [x[0] + h * v * ca.cos(x[2]), x[1] + h * v * ca.sin(x[2]), x[2] + h * om]
    return J, n


def main():
    cases = json.load(open(sys.argv[1]))["cases"]
    repeat = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    out = {}
    for i, c in enumerate(cases):
        p = c["problem"]
        n = p["horizon_steps"] if "horizon_steps" in p else round(p["horizon"] / p["pred_step"])
        u = ca.SX.sym("u", 2 * n)
        J, _ = objective(p, [u[j] for j in range(2 * n)])
        solver = ca.nlpsol("s", "ipopt", {"x": u, "f": J}, {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-10, "ipopt.bound_relax_factor": 0.0, "ipopt.sb": "yes"})
        lb = [-p["v_max"], -p["omega_max"]] * n
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = solver(x0=[0.0] * (2 * n), lbx=lb, ubx=[-v for v in lb])
            times.append(time.perf_counter() - t0)
        times.sort()
        out[str(i)] = times[len(times) // 2]
        f = float(r["f"])
        print(f"case {i}: {p['controller']} N={n} IPOPT {out[str(i)] * 1e3:.3f} ms, objective {f:.9f} (oracle {c['best_objective']:.9f})", file=sys.stderr)
    json.dump(out, sys.stdout, indent=1)


if __name__ == "__main__":
    main()
