"""The peers: CasADi's solvers timed on the fine-step actor problems, as their documentation has
them, and their answers written for the harness to verify (`src/bench/peers.rs`).

Peers (CasADi 3.8.2 from PyPI, SX expressions, every nlpsol built outside the timing):

- ipopt-ss       IPOPT, single shooting over the 2N actions (the oracle's NLP), exact Hessian, MUMPS.
- ipopt-ms       IPOPT, multiple shooting: w = [x0, u0, x1, u1, ..., x_{N-1}, u_{N-1}, x_N],
                 x0 fixed by lbx = ubx, g_k = x_{k+1} - F(x_k, u_k) = 0.
- fatrop         fatrop on the multiple-shooting NLP, structure_detection "auto" (g rows tagged
                 `equality`), fatrop's own inertia correction (see NOTES).
- sqp-hpipm      sqpmethod + HPIPM on the multiple-shooting NLP (OCP structure given: N, nx, nu, ng),
                 exact Hessian convexified by eigen-clip.
- sqp-hpipm-rti  the same with max_iter 1 (one real-time iteration per step); closed loops only.
- sqp-daqp       sqpmethod + DAQP (dense dual active set) on the single-shooting NLP, eigen-clip.
- alpaqa         alpaqa's ALM/PANOC (L-BFGS) on the single-shooting NLP, the box as bounds on x.

Cold solves: every case of FINE_CASES.json from zero actions (multiple shooting: the states of the
zero-action roll-out, x_k = x0), REPEAT times, median time. Warm closed loops: N steps of
delta = h = 1.2/N on the noise-free Euler plant from each warm start, the first step cold, every
later one warm-started from the previous solution shifted one stage (primal, and the multipliers
where the solver takes them). Only `solver(...)` is timed (time.perf_counter).

Every answer is the solver's actions clipped into the box (interior-point and SQP peers end up to
~1e-8 outside it; a plant only takes actions in the box), with the single-shooting objective
CasADi evaluates there as its claimed objective: the harness re-evaluates it with its own code and
checks both agree (1e-8), then judges stationarity.

Usage: peers.py FINE_CASES.json OUT.json [--repeat R] [--tolerances 1e-6,1e-8,1e-10]
       [--peers a,b] [--warm-starts 0,1] [--no-warm] [--at name=tol,name=tol]
       [--warm-at name=tol,name=none]
--at: cold solves only, once, at one tolerance per named peer (tests/peers_oracle.rs).
--warm-at: closed loops only, at one tolerance per named peer (the tolerances `mpcrl bench
--held-tolerances` prints from the cold pass; benches/peers/run.sh).

NOTES (evidence in the CasADi 3.8 sources, casadi/interfaces/*):
- fatrop: `convexify_strategy` is accepted by FatropInterface::init (it replaces the Hessian's
  sparsity by the convexified one) but fatrop_runtime.hpp never calls casadi_convexify_eval: the
  Hessian values are then read with the wrong sparsity and fatrop stalls (1000 iterations, 1e-5
  off at N = 12). Without it fatrop converges (its IPOPT-like inertia correction handles the
  semi-definite weights). fatrop's acceptable heuristic counts `acceptable_counter >= acceptable_iter`,
  so acceptable_iter 0 would stop at the first acceptable iterate: it is disabled by a large count.
  fatrop 1.1.x has no warm-start option (only the primal initial guess; its equality multipliers
  are recomputed by least squares and bound multipliers reset).
- sqpmethod's eigen-clip (CasADi's own symmetric QR, Convexify): on the dense single-shooting
  Hessian it fails with the default max_iter_eig 200 from N = 12 ("Failure in convexification",
  casadi issue #2973), needs ~1000 at N = 48, ~2000 at N = 60 and fails even at 20000 for some
  N = 120 Hessians; its work vector, 2 (n - 1) max_iter_eig doubles, is allocated per call (1e5
  cost ~30 ms a call at N = 12). sqp-daqp uses 2000 (see DAQP_MAX_ITER_EIG). When it fails,
  sqpmethod returns the initial point without a return_status (stats() raises; recorded as
  such). The 5x5 stage blocks of the multiple-shooting Hessian need only the default. Clipping
  also slows the SQP to linear convergence where the Hessian is indefinite: sqp-hpipm gets
  max_iter 1000 (sql from start 3 takes ~110 iterations at 1e-6, ~530 at 1e-8, N = 120); sqp-daqp
  keeps CasADi's default 50, as its dense iterations cost 4-60 ms from N = 48 (and it does not
  converge within 50 there anyway).
- HPIPM is left at the interface's defaults (mode "robust"): tighter res_*_max (1e-10) and
  iter_max 100 gave the same optima 5-10x slower. DAQP's primal_tol is 1e-10 (default 1e-6: its
  QP solutions broke the bounds by ~5e-8, above tol_pr 1e-8).
- HPIPM (doc_conic("hpipm")): variables [x0 u0 x1 u1 ...], constraints [gap0 lincon0 gap1 ...],
  gaps A_k x_k + B_k u_k - I x_{k+1}; either all of N, nx, nu, ng or none (automatic detection);
  the interface asserts len(nu) == N + 1 (the doc's "length N" is outdated).
- alpaqa: the interface has no iteration count in stats (iterations -1); its options go to
  ALMParams / PANOCParams / LBFGSParams by name ("alpaqa": {"alm": {...}, "panoc": {...}});
  PANOC's default max_iter (100) stops short of tolerances below ~1e-5, so it is raised.
"""
import argparse
import copy
import json
import math
import os
import platform
import sys
import time

import casadi as ca

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import fine_cases  # noqa: E402  (NS, STARTS, problem())

PEER_NAMES = ["ipopt-ss", "ipopt-ms", "fatrop", "sqp-hpipm", "sqp-hpipm-rti", "sqp-daqp", "alpaqa"]
DEFAULT_TOLERANCES = [1e-6, 1e-8, 1e-10]
CONTROLLERS = ["mpc", "rql", "sql"]
BIG = 1_000_000  # "never" for fatrop's acceptable_iter


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# ---- the problem -------------------------------------------------------------------------------

def horizon(p):
    return p["horizon_steps"] if "horizon_steps" in p else round(p["horizon"] / p["pred_step"])


def goal_frame(p, state=None):
    """The start state in the goal frame (as ipopt_cases.objective does)."""
    s = p["state"] if state is None else state
    gx, gy, gt = p["goal"]
    dx, dy = s[0] - gx, s[1] - gy
    return [math.cos(gt) * dx + math.sin(gt) * dy, -math.sin(gt) * dx + math.cos(gt) * dy, s[2] - gt]


def group_key(p):
    """Everything of a problem but its state: problems with one key share one NLP."""
    q = {k: v for k, v in p.items() if k != "state"}
    return json.dumps(q, sort_keys=True)


def stage_cost(p, k, n, chi):
    """gamma^k rho (MPC; RQL before the last stage) or the critic Q = theta . phi (RQL's last
    stage, every stage of SQL), as ipopt_cases.objective."""
    ctl, w, gamma = p["controller"], p["weights"], p.get("gamma", 1.0)
    if ctl == "mpc" or (ctl == "rql" and k < n - 1):
        return gamma ** k * sum(w[i] * chi[i] ** 2 for i in range(5))
    theta = p["critic"]["theta"]
    phi = [chi[i] * chi[j] for i in range(5) for j in range(i, 5)]
    return sum(t * f for t, f in zip(theta, phi))


def euler(x, u, h):
    return ca.vertcat(x[0] + h * u[0] * ca.cos(x[2]), x[1] + h * u[0] * ca.sin(x[2]), x[2] + h * u[1])


def ss_nlp(p):
    """Single shooting: x = the 2N actions, p = the start state in the goal frame."""
    n, h = horizon(p), p["pred_step"]
    u = ca.SX.sym("u", 2 * n)
    s = ca.SX.sym("s", 3)
    x, terms = s, []
    for k in range(n):
        uk = u[2 * k:2 * k + 2]
        terms.append(stage_cost(p, k, n, [x[0], x[1], x[2], uk[0], uk[1]]))
        x = euler(x, uk, h)
    return {"x": u, "p": s, "f": ca.sum1(ca.vertcat(*terms))}


def ms_nlp(p):
    """Multiple shooting, stage-wise: w = [x0(3), u0(2), ..., x_{N-1}, u_{N-1}, x_N(3)],
    g_k = x_{k+1} - F(x_k, u_k) (the gap form fatrop requires, +I on x_{k+1})."""
    n, h = horizon(p), p["pred_step"]
    X = [ca.SX.sym(f"x{k}", 3) for k in range(n + 1)]
    U = [ca.SX.sym(f"u{k}", 2) for k in range(n)]
    w, g, terms = [], [], []
    for k in range(n):
        w += [X[k], U[k]]
        terms.append(stage_cost(p, k, n, [X[k][0], X[k][1], X[k][2], U[k][0], U[k][1]]))
        g.append(X[k + 1] - euler(X[k], U[k], h))
    w.append(X[n])
    return {"x": ca.vertcat(*w), "f": ca.sum1(ca.vertcat(*terms)), "g": ca.vertcat(*g)}


# ---- the peers ---------------------------------------------------------------------------------

SQP_COMMON = {"hessian_approximation": "exact", "convexify_strategy": "eigen-clip", "print_header": False,
              "print_iteration": False, "print_status": False, "print_time": False}
IPOPT_COMMON = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.hessian_approximation": "exact",
                "ipopt.linear_solver": "mumps", "ipopt.bound_relax_factor": 0.0, "ipopt.acceptable_iter": 0}
# IPOPT's warm start (options reference, "Warm Start"; Ipopt docs "Warm-starting"): take the given
# primal-dual point (warm_start_init_point), push it, the slacks and the bound multipliers only
# marginally off the bounds (the warm_start_* pushes, default 1e-3), and start the barrier small
# (mu_init, default 0.1) so the point is not thrown back to the centre. 1e-6 for all: of
# {defaults, 1e-9 pushes with mu_init 1e-4 / 1e-6, 1e-6 pushes with mu_init 1e-6}, tried on the
# N = 48 loops, the fewest iterations.
IPOPT_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-6,
              "ipopt.warm_start_bound_frac": 1e-6, "ipopt.warm_start_slack_bound_push": 1e-6,
              "ipopt.warm_start_slack_bound_frac": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
              "ipopt.mu_init": 1e-6}
HPIPM_QP = {"error_on_fail": False}  # HPIPM at the interface's defaults (mode "robust")
# the dense eigen-clip of sqp-daqp: CasADi's default max_iter_eig (200) fails from N = 12 (issue
# #2973). 2000 covers what the dense Hessians need up to N = 60 at most points (measured: 500 at
# N = 12, 1000 at N = 48, 2000 at N = 60); at N = 96, 120 they need 5000-20000+ QR sweeps or fail,
# and at 5000 a warm N = 96 step took 2.9 s (50 SQP iterations of ~60 ms, unconverged), the loops
# of N = 96, 120 alone more than an hour. At 2000 they fail at the convexification (sqpmethod
# returns its initial point). The work vector is 2 (2N - 1) max_iter_eig doubles, per call.
DAQP_MAX_ITER_EIG = 2000.0
DAQP_QP = {"error_on_fail": False, "daqp": {"primal_tol": 1e-10}}


class Peer:
    def __init__(self, name, plugin, formulation, qpsol, tolerance_option, cold=True, warm_takes_lam=False, warm_note=""):
        self.name, self.plugin, self.formulation, self.qpsol = name, plugin, formulation, qpsol
        self.tolerance_option, self.cold, self.warm_takes_lam, self.warm_note = tolerance_option, cold, warm_takes_lam, warm_note

    @property
    def ms(self):
        return self.formulation == "multiple-shooting"

    @property
    def ipopt(self):
        return self.plugin == "ipopt"

    def options(self, n, tol, warm=False, describe=False):
        """The nlpsol options at horizon n and tolerance tol (tol None: without the tolerance;
        describe: N-dependent entries as text, for the file)."""
        name = self.name
        if name in ("ipopt-ss", "ipopt-ms"):
            o = dict(IPOPT_COMMON)
            if warm:
                o.update(IPOPT_WARM)
            if tol is not None:
                o["ipopt.tol"] = tol
        elif name == "fatrop":
            f = {"print_level": 0, "acceptable_iter": BIG, "max_iter": 1000}
            if tol is not None:
                f["tol"] = tol
            o = {"structure_detection": "auto", "equality": "[True] * 3N" if describe else [True] * (3 * n),
                 "fatrop": f, "print_time": False}
        elif name in ("sqp-hpipm", "sqp-hpipm-rti"):
            qp = copy.deepcopy(HPIPM_QP)
            if describe:
                qp.update({"N": "N", "nx": "[3] * (N + 1)", "nu": "[2] * N + [0]", "ng": "[0] * (N + 1)"})
            else:
                qp.update({"N": n, "nx": [3] * (n + 1), "nu": [2] * n + [0], "ng": [0] * (n + 1)})
            # eigen-clip can leave sqpmethod converging linearly (sql from start 3: ~0.96 per
            # iteration), so not CasADi's default max_iter of 50
            o = dict(SQP_COMMON, qpsol="hpipm", qpsol_options=qp, max_iter=1000)
            if name == "sqp-hpipm-rti":
                o["max_iter"] = 1
            if tol is not None:
                o["tol_du"] = tol
                o["tol_pr"] = tol
        elif name == "sqp-daqp":
            # CasADi's default max_iter (50): the dense eigen-clip leaves it converging linearly at
            # 4-50 ms an iteration from N = 48, so 1000 iterations would be tens of seconds a solve
            o = dict(SQP_COMMON, qpsol="daqp", qpsol_options=copy.deepcopy(DAQP_QP), max_iter_eig=DAQP_MAX_ITER_EIG,
                     max_iter=50)
            if tol is not None:
                o["tol_du"] = tol
                o["tol_pr"] = tol
        elif name == "alpaqa":
            alm = {} if tol is None else {"tolerance": tol}
            o = {"alpaqa": {"alm": alm, "panoc": {"max_iter": 20000}}, "print_time": False}
        else:
            raise KeyError(name)
        if describe and name in self.SHARES_HESSIAN:
            o["hess_lag"] = ("CasADi's own nlp_hess_l of the problem's first nlpsol, handed to its other tolerances "
                             "and variants (build time only)")
        return o

    # single shooting's dense Hessian takes CasADi seconds to generate at N = 120: the nlp_hess_l
    # CasADi generates for the first nlpsol of a problem is handed to the later ones (other
    # tolerances, IPOPT's warm-start variant) through the plugins' `hess_lag` option. The same
    # Function, so the same solve; only the build is shorter.
    SHARES_HESSIAN = ("ipopt-ss", "sqp-daqp")

    def build(self, nlp, n, tol, warm=False, hess_cache=None):
        o = self.options(n, tol, warm)
        share = hess_cache is not None and self.name in self.SHARES_HESSIAN
        if share and "hess" in hess_cache:
            o["hess_lag"] = hess_cache["hess"]
        S = ca.nlpsol(self.name.replace("-", "_"), self.plugin, nlp, o)
        if share and "hess" not in hess_cache:
            hess_cache["hess"] = S.get_function("nlp_hess_l")
        return S


PEERS = {
    "ipopt-ss": Peer("ipopt-ss", "ipopt", "single-shooting", None, "ipopt.tol", warm_takes_lam=True,
                     warm_note="steps >= 1: the warm_options (warm_start_init_point yes ...), shifted actions and lam_x"),
    "ipopt-ms": Peer("ipopt-ms", "ipopt", "multiple-shooting", None, "ipopt.tol", warm_takes_lam=True,
                     warm_note="steps >= 1: the warm_options (warm_start_init_point yes ...), shifted states and actions, lam_x and lam_g"),
    "fatrop": Peer("fatrop", "fatrop", "multiple-shooting", None, "fatrop.tol",
                   warm_note="shifted states and actions as x0 (fatrop 1.1.x takes no multipliers and has no warm-start option)"),
    "sqp-hpipm": Peer("sqp-hpipm", "sqpmethod", "multiple-shooting", "hpipm", "tol_du (and tol_pr, set equal)", warm_takes_lam=True,
                      warm_note="shifted states, actions, lam_x and lam_g"),
    "sqp-hpipm-rti": Peer("sqp-hpipm-rti", "sqpmethod", "multiple-shooting", "hpipm", None, cold=False, warm_takes_lam=True,
                          warm_note="one SQP iteration per step from the shifted states, actions, lam_x and lam_g"),
    "sqp-daqp": Peer("sqp-daqp", "sqpmethod", "single-shooting", "daqp", "tol_du (and tol_pr, set equal)", warm_takes_lam=True,
                     warm_note="shifted actions and lam_x"),
    "alpaqa": Peer("alpaqa", "alpaqa", "single-shooting", None, "alpaqa.alm.tolerance",
                   warm_note="shifted actions as x0 (no general constraints, so no multipliers)"),
}


# ---- solving -----------------------------------------------------------------------------------

def finite(v):
    return v is not None and isinstance(v, (int, float)) and math.isfinite(v)


def within(f, best, rel=1e-6):
    return finite(f) and abs(f - best) <= rel * abs(best)


def clean(v):
    """JSON-safe: non-finite floats become null."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    return v


class Problem:
    """One NLP (a problem's key: everything but the state) in the peer's formulation."""

    def __init__(self, p, ms):
        self.p, self.ms, self.n, self.h = p, ms, horizon(p), p["pred_step"]
        self.vmax, self.wmax = p["v_max"], p["omega_max"]
        self.nlp = ms_nlp(p) if ms else ss_nlp(p)
        ss = self.nlp if not ms else ss_nlp(p)
        self.f_ss = ca.Function("f_ss", [ss["x"], ss["p"]], [ss["f"]])

    def answer(self, x, s):
        """The answer of a solve: its actions clipped into the box, and the single-shooting
        objective at them (goal-frame state s)."""
        acts = [[min(max(a[0], -self.vmax), self.vmax), min(max(a[1], -self.wmax), self.wmax)]
                for a in self.actions(x)]
        if not all(math.isfinite(v) for a in acts for v in a):
            return acts, None
        flat = [v for a in acts for v in a]
        return acts, float(self.f_ss(ca.DM(flat), ca.DM(list(s))))

    def nx(self):
        return 5 * self.n + 3 if self.ms else 2 * self.n

    def u_index(self, k):
        return (5 * k + 3, 5 * k + 4) if self.ms else (2 * k, 2 * k + 1)

    def bounds(self, s):
        """lbx, ubx (and for SS the parameter) at goal-frame state s."""
        n = self.n
        if self.ms:
            lb, ub = [], []
            for k in range(n):
                lb += (list(s) if k == 0 else [-math.inf] * 3) + [-self.vmax, -self.wmax]
                ub += (list(s) if k == 0 else [math.inf] * 3) + [self.vmax, self.wmax]
            lb += [-math.inf] * 3
            ub += [math.inf] * 3
            return lb, ub
        lb = [-self.vmax, -self.wmax] * n
        return lb, [-v for v in lb]

    def cold_x0(self, s):
        """Zero actions; multiple shooting: the states of their roll-out (x_k = x0)."""
        if self.ms:
            return (list(s) + [0.0, 0.0]) * self.n + list(s)
        return [0.0] * (2 * self.n)

    def args(self, s, x0, lam_x0=None, lam_g0=None):
        lb, ub = self.bounds(s)
        a = {"x0": ca.DM(x0), "lbx": ca.DM(lb), "ubx": ca.DM(ub)}
        if self.ms:
            a["lbg"] = ca.DM.zeros(3 * self.n)
            a["ubg"] = ca.DM.zeros(3 * self.n)
        else:
            a["p"] = ca.DM(list(s))
        if lam_x0 is not None:
            a["lam_x0"] = ca.DM(lam_x0)
        if lam_g0 is not None and self.ms:
            a["lam_g0"] = ca.DM(lam_g0)
        return a

    def actions(self, x):
        return [[x[i], x[j]] for i, j in (self.u_index(k) for k in range(self.n))]

    def shift_x(self, x, s):
        """Drop stage 0, repeat the last stage; the new x0 is the state s."""
        n = self.n
        if self.ms:
            st = [x[5 * k:5 * k + 5] for k in range(n)]
            xn = x[5 * n:5 * n + 3]
            new = []
            for k in range(n - 1):
                new += st[k + 1]
            new += xn + st[n - 1][3:5]
            new += xn
            new[0:3] = list(s)
            return new
        return x[2:] + x[-2:]

    def shift_lam_x(self, lam):
        n = self.n
        if self.ms:
            st = [lam[5 * k:5 * k + 5] for k in range(n)]
            ln = lam[5 * n:5 * n + 3]
            new = []
            for k in range(n - 1):
                new += st[k + 1]
            new += ln + st[n - 1][3:5]
            new += ln
            return new
        return lam[2:] + lam[-2:]

    def shift_lam_g(self, lam):
        return lam[3:] + lam[-3:] if lam else lam


def stats_of(solver):
    try:
        st = solver.stats()
    except Exception as e:  # sqpmethod's stats() raises when it stopped before setting return_status
        return -1, False, ("no return_status: sqpmethod stopped early (a failed convexification or evaluation; "
                           f"stats(): {str(e).strip().splitlines()[-1]})")
    it = st.get("iter_count", -1)
    it = int(it) if isinstance(it, (int, float)) and it is not None else -1
    rs = st.get("return_status")
    if isinstance(rs, str):
        status = rs
    else:
        status = str(st.get("unified_return_status", "unknown"))
        if rs is not None:
            status += f" (return {rs})"
    return it, bool(st.get("success", False)), status


def solve_once(solver, args):
    """(time, result dict or None, error text)."""
    t0 = time.perf_counter()
    try:
        r = solver(**args)
        err = None
    except Exception as e:
        r, err = None, str(e).strip().splitlines()[-1] if str(e).strip() else repr(e)
    return time.perf_counter() - t0, r, err


def unpack(prob, r):
    x = [float(v) for v in r["x"].full().ravel()]
    lam_x = [float(v) for v in r["lam_x"].full().ravel()]
    lam_g = [float(v) for v in r["lam_g"].full().ravel()] if prob.ms else []
    return x, lam_x, lam_g, float(r["f"])


def cold_case(peer, prob, solver, case_i, p, repeat):
    s = goal_frame(p)
    args = prob.args(s, prob.cold_x0(s))
    times, r, err = [], None, None
    for _ in range(repeat):
        t, r, err = solve_once(solver, args)
        times.append(t)
    times.sort()
    out = {"case": case_i, "median_s": times[len(times) // 2], "iterations": -1, "success": False,
           "status": None, "objective": None, "actions": None}
    if r is None:
        out["status"] = f"exception: {err}"
        return out
    it, ok, status = stats_of(solver)
    x, _, _, _ = unpack(prob, r)
    acts, f = prob.answer(x, s)
    out.update(iterations=it, success=ok, status=status, objective=f, actions=acts)
    return out


def warm_loop(peer, prob, solver_cold, solver_warm, controller, n, start_i, start):
    """N steps of the closed loop on the Euler plant (goal at the origin, world = goal frame)."""
    h = prob.h
    s = list(start)
    every = max(1, n // 8)
    plan = None  # (x, lam_x, lam_g) of the previous step
    steps = []
    for i in range(n):
        p = fine_cases.problem(controller, n, s)
        gs = goal_frame(p)
        if plan is None:
            solver = solver_cold
            args = prob.args(gs, prob.cold_x0(gs))
        else:
            solver = solver_warm
            x0 = prob.shift_x(plan[0], gs)
            if peer.warm_takes_lam:
                args = prob.args(gs, x0, prob.shift_lam_x(plan[1]), prob.shift_lam_g(plan[2]))
            else:
                args = prob.args(gs, x0)
        t, r, err = solve_once(solver, args)
        rec = {"time_s": t, "iterations": -1, "success": False, "state": [float(v) for v in s], "objective": None,
               "actions": None}
        good = False
        if r is not None:
            x, lam_x, lam_g, _ = unpack(prob, r)
            acts = prob.actions(x)
            it, ok, status = stats_of(solver)
            rec["iterations"] = it
            if not ok:
                rec["status"] = status
            if all(math.isfinite(v) for a in acts for v in a):
                good = True
                rec["success"] = ok
                u0 = [min(max(acts[0][0], -prob.vmax), prob.vmax), min(max(acts[0][1], -prob.wmax), prob.wmax)]
                plan = (x, lam_x, lam_g)
        if not good:
            # the shifted previous plan's first action, clamped to the box (zero at the first step)
            if plan is not None:
                shifted = (prob.shift_x(plan[0], gs), prob.shift_lam_x(plan[1]), prob.shift_lam_g(plan[2]))
                a = prob.actions(shifted[0])[0]
                plan = shifted
            else:
                a = [0.0, 0.0]
            u0 = [min(max(a[0], -prob.vmax), prob.vmax), min(max(a[1], -prob.wmax), prob.wmax)]
            if r is None:
                rec["status"] = f"exception: {err}"
        if (i == 0 or i % every == 0) and r is not None:
            rec["actions"], rec["objective"] = prob.answer(unpack(prob, r)[0], gs)
        steps.append(rec)
        v, w = u0
        s = [s[0] + h * v * math.cos(s[2]), s[1] + h * v * math.sin(s[2]), s[2] + h * w]
    return {"controller": controller, "horizon_steps": n, "start": start_i, "steps": steps}


# ---- driver ------------------------------------------------------------------------------------

def probe(peer):
    """Build and run the peer on a small problem: None, or why it cannot."""
    try:
        p = fine_cases.problem("sql", 4, fine_cases.STARTS[0])
        p["pred_step"] = 0.3
        prob = Problem(p, peer.ms)
        tol = 1e-6 if peer.cold else None
        S = peer.build(prob.nlp, prob.n, tol)
        s = goal_frame(p)
        S(**prob.args(s, prob.cold_x0(s)))
        stats_of(S)
        return None
    except Exception as e:
        return str(e).strip().splitlines()[-1] if str(e).strip() else repr(e)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fine_cases")
    ap.add_argument("out")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--tolerances", default=",".join(repr(t) for t in DEFAULT_TOLERANCES))
    ap.add_argument("--peers", default=",".join(PEER_NAMES))
    ap.add_argument("--warm-starts", default="0,1")
    ap.add_argument("--no-warm", action="store_true")
    ap.add_argument("--at", default=None, help="name=tol,...: one tolerance per named peer, cold only, repeat 1")
    ap.add_argument("--warm-at", default=None, help="name=tol,...: one tolerance per named peer (none: without), closed loops only")
    a = ap.parse_args()

    cases = json.load(open(a.fine_cases))["cases"]
    tolerances = [float(t) for t in a.tolerances.split(",") if t.strip()]
    names = [n.strip() for n in a.peers.split(",") if n.strip()]
    repeat, warm_on = a.repeat, not a.no_warm
    at, cold_on = None, True

    def per_peer(text):
        out = {}
        for kv in text.split(","):
            if not kv.strip():
                continue
            k, v = kv.split("=")
            out[k.strip()] = None if v.strip().lower() in ("null", "none") else float(v)
        return out

    if a.at:
        at = per_peer(a.at)
        names, repeat, warm_on = list(at), 1, False
    elif a.warm_at:
        at = per_peer(a.warm_at)
        names, warm_on, cold_on = list(at), True, False
    for nm in names:
        if nm not in PEERS:
            sys.exit(f"unknown peer {nm!r} (known: {', '.join(PEER_NAMES)})")
    warm_idx = [int(i) for i in a.warm_starts.split(",") if i.strip()]
    warm_starts = [list(fine_cases.STARTS[i]) for i in warm_idx]

    # the problems: cold cases and warm loops grouped by NLP (everything but the state)
    groups = {}
    for i, c in enumerate(cases):
        p = c["problem"]
        groups.setdefault(group_key(p), {"p": p, "cases": [], "loops": []})["cases"].append(i)
    if warm_on:
        for n in fine_cases.NS:
            for ctl in CONTROLLERS:
                p = fine_cases.problem(ctl, n, warm_starts[0] if warm_starts else fine_cases.STARTS[0])
                groups.setdefault(group_key(p), {"p": p, "cases": [], "loops": []})["loops"].append((ctl, n))
    order = sorted(groups.values(), key=lambda g: (horizon(g["p"]), CONTROLLERS.index(g["p"]["controller"])
                                                   if g["p"]["controller"] in CONTROLLERS else 9))

    t_start = time.perf_counter()
    peers_out = []
    for nm in names:
        peer = PEERS[nm]
        entry = {"name": nm, "solver": peer.plugin, "formulation": peer.formulation, "qpsol": peer.qpsol,
                 "options": clean(peer.options(0, None, describe=True)), "tolerance_option": peer.tolerance_option,
                 "available": True, "missing": None, "runs": []}
        if nm in ("ipopt-ss", "ipopt-ms"):
            entry["warm_options"] = dict(IPOPT_WARM)
        entry["warm_start"] = peer.warm_note
        why = probe(peer)
        if why is not None:
            entry.update(available=False, missing=why)
            log(f"{nm}: unavailable: {why}")
            peers_out.append(entry)
            continue
        tols = [at[nm]] if at is not None else (tolerances if peer.cold else [None])
        t_peer = time.perf_counter()
        runs = [{"tolerance": tol, "cold": [], "warm": []} for tol in tols]
        for g in order:
            p = g["p"]
            n = horizon(p)
            prob = None
            hc = {}  # this problem's nlp_hess_l, shared across its tolerances (see Peer.build)
            for tol, run in zip(tols, runs):
                want_cold = cold_on and peer.cold and tol is not None and bool(g["cases"])
                want_warm = warm_on and bool(g["loops"])
                if not (want_cold or want_warm):
                    continue
                tb = time.perf_counter()
                if prob is None:
                    prob = Problem(p, peer.ms)
                try:
                    S = peer.build(prob.nlp, n, tol, hess_cache=hc)
                    Sw = peer.build(prob.nlp, n, tol, warm=True, hess_cache=hc) if (want_warm and peer.ipopt) else S
                    build_err = None
                except Exception as e:
                    S = Sw = None
                    build_err = str(e).strip().splitlines()[-1]
                tb = time.perf_counter() - tb
                tc = time.perf_counter()
                if want_cold:
                    for ci in g["cases"]:
                        if S is None:
                            run["cold"].append({"case": ci, "median_s": None, "iterations": -1, "success": False,
                                                "status": f"build failed: {build_err}", "objective": None, "actions": None})
                        else:
                            run["cold"].append(cold_case(peer, prob, S, ci, cases[ci]["problem"], repeat))
                tc = time.perf_counter() - tc
                tw = time.perf_counter()
                if want_warm and S is not None:
                    for ctl, n2 in g["loops"]:
                        for si, st in enumerate(warm_starts):
                            run["warm"].append(warm_loop(peer, prob, S, Sw, ctl, n2, si, st))
                tw = time.perf_counter() - tw
                del S, Sw
                cold_part = ""
                if want_cold:
                    rows = [r for r in run["cold"] if r["case"] in g["cases"]]
                    ok = sum(1 for r in rows if within(r["objective"], cases[r["case"]]["best_objective"]))
                    meds = sorted(r["median_s"] for r in rows if finite(r["median_s"]))
                    cold_part = f" cold {meds[len(meds) // 2] * 1e3:.2f} ms ({ok}/{len(rows)} within 1e-6)," if meds else ""
                warm_part = ""
                if want_warm:
                    ts = sorted(st["time_s"] for l in run["warm"] if l["horizon_steps"] == n and l["controller"] == p["controller"]
                                for st in l["steps"][1:])
                    warm_part = f" warm step {ts[len(ts) // 2] * 1e3:.2f} ms," if ts else ""
                log(f"{nm} tol {tol} {p['controller']} N={n}: build {tb:.2f} s,{cold_part}{warm_part} [cold {tc:.1f} s, warm {tw:.1f} s]"
                    + (f" BUILD FAILED: {build_err}" if build_err else ""))
        for run in runs:
            run["cold"].sort(key=lambda r: r["case"])
            run["warm"].sort(key=lambda l: (l["horizon_steps"], CONTROLLERS.index(l["controller"]), l["start"]))
        entry["runs"] = runs
        log(f"{nm}: {time.perf_counter() - t_peer:.1f} s")
        peers_out.append(entry)

    doc = {"about": f"CasADi {ca.__version__} peers on the fine-step actor problems of {os.path.basename(a.fine_cases)}: "
                    f"cold from zero (median of {repeat} solves) and warm closed loops (N steps of h on the Euler plant, "
                    f"shifted warm starts); each nlpsol built outside the timing, only solver(...) timed with time.perf_counter",
           "versions": {"casadi": ca.__version__, "python": platform.python_version(), "platform": platform.platform()},
           "repeat": repeat, "warm_starts": warm_starts, "peers": peers_out}
    tmp = a.out + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(clean(doc), fh, allow_nan=False)
    os.replace(tmp, a.out)
    summary(doc, cases)
    log(f"total {time.perf_counter() - t_start:.1f} s; wrote {a.out}")


def summary(doc, cases):
    def med(v):
        v = sorted(x for x in v if finite(x))
        return v[len(v) // 2] if v else float("nan")

    log("\ncold: median over the cases of each N of the median solve [ms]; within: objectives within 1e-6 (relative) of best")
    for e in doc["peers"]:
        for r in e["runs"]:
            if not r["cold"]:
                continue
            ns = sorted({horizon(cases[c["case"]]["problem"]) for c in r["cold"]})
            cells = []
            for n in ns:
                rows = [c for c in r["cold"] if horizon(cases[c["case"]]["problem"]) == n]
                cells.append(f"N={n}: {med([c['median_s'] for c in rows]) * 1e3:8.2f}")
            ok = sum(1 for c in r["cold"] if within(c["objective"], cases[c["case"]]["best_objective"]))
            succ = sum(1 for c in r["cold"] if c["success"])
            log(f"  {e['name']:14s} tol {r['tolerance']!s:6s} " + " ".join(cells) +
                f"  within {ok}/{len(r['cold'])}, success {succ}/{len(r['cold'])}")
    log("warm: median step over the loops of each N (the first, cold step left out) [ms]")
    for e in doc["peers"]:
        for r in e["runs"]:
            if not r["warm"]:
                continue
            ns = sorted({l["horizon_steps"] for l in r["warm"]})
            cells = []
            for n in ns:
                ts = [s["time_s"] for l in r["warm"] if l["horizon_steps"] == n for s in l["steps"][1:]]
                cells.append(f"N={n}: {med(ts) * 1e3:8.2f}")
            nsteps = sum(len(l["steps"]) for l in r["warm"])
            succ = sum(1 for l in r["warm"] for s in l["steps"] if s["success"])
            log(f"  {e['name']:14s} tol {r['tolerance']!s:6s} " + " ".join(cells) + f"  success {succ}/{nsteps}")


if __name__ == "__main__":
    main()
