//! Property tests: the goal frame, the gradient, and every backend on random box-bounded problems.
#![allow(clippy::needless_range_loop)]

use std::f64::consts::PI;

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::{from_goal_frame, to_goal_frame, wrap_heading, Limits};
use mpcrl::solvers::stationarity::stationarity;
use mpcrl::solvers::{
    gradient_scale, make_backend, BackendKind, BackendSettings, Nlp, SolveStatus,
};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn goal_frame_round_trip(x in -50.0..50.0f64, y in -50.0..50.0f64, th in -20.0..20.0f64,
                             gx in -50.0..50.0f64, gy in -50.0..50.0f64, gth in -20.0..20.0f64) {
        let (p, g) = ([x, y, th], [gx, gy, gth]);
        let local = to_goal_frame(p, g);
        prop_assert!(local[2] >= -PI && local[2] <= PI);
        prop_assert!((local[0].hypot(local[1]) - (x - gx).hypot(y - gy)).abs() < 1e-9);
        let back = from_goal_frame(local, g);
        prop_assert!((back[0] - x).abs() < 1e-9 && (back[1] - y).abs() < 1e-9);
        prop_assert!(wrap_heading(back[2] - th).abs() < 1e-9);
    }

    #[test]
    fn gradient_matches_central_differences(ctl in 0usize..3, n in 1usize..25, seed in any::<u64>(),
                                            sx in -3.0..3.0f64, sy in -3.0..3.0f64, sth in -PI..PI) {
        let mut s = seed;
        let mut next = move || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0 };
        let theta: Vec<f64> = (0..15).map(|_| 5.0 * next()).collect(); // indefinite in general
        let spec = ActorSpec {
            controller: Controller::ALL[ctl], horizon_steps: n, pred_step: 0.1 + 0.1 * next().abs(),
            weights: [1.0 + next().abs(), 10.0 * next().abs(), next().abs(), 0.1 * next().abs(), 0.1 * next().abs()],
            gamma: 0.9 + 0.1 * next().abs(), limits: Limits { v_max: 0.22, omega_max: 2.84 },
            critic: Some(Critic { features: Features::Quadratic, theta }),
        };
        let p = ActorProblem::new(spec, [sx, sy, sth]);
        let u: Vec<f64> = (0..p.dim()).map(|i| p.upper()[i] * next()).collect();
        let mut g = vec![0.0; p.dim()];
        p.cost_gradient(&u, &mut g);
        let scale = g.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        for i in 0..p.dim() {
            let (mut a, mut b) = (u.clone(), u.clone());
            a[i] += 1e-6;
            b[i] -= 1e-6;
            let fd = (p.cost(&a) - p.cost(&b)) / 2e-6;
            prop_assert!((g[i] - fd).abs() / scale < 1e-6, "i = {}: {} vs {}", i, g[i], fd);
        }
    }
}

/// f = Σ aᵢ(xᵢ − cᵢ)² + b·Σ sin(wᵢ xᵢ) + e·x₀x₁ on a random box.
#[derive(Debug, Clone)]
struct Random {
    a: Vec<f64>,
    c: Vec<f64>,
    w: Vec<f64>,
    b: f64,
    e: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Nlp for Random {
    fn dim(&self) -> usize {
        self.a.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lo
    }
    fn upper(&self) -> &[f64] {
        &self.hi
    }
    fn cost(&self, x: &[f64]) -> f64 {
        let mut f = self.e * x[0] * x[x.len() - 1];
        for i in 0..x.len() {
            f += self.a[i] * (x[i] - self.c[i]).powi(2) + self.b * (self.w[i] * x[i]).sin();
        }
        f
    }
    fn cost_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        let n = x.len();
        for i in 0..n {
            g[i] = 2.0 * self.a[i] * (x[i] - self.c[i])
                + self.b * self.w[i] * (self.w[i] * x[i]).cos();
        }
        g[0] += self.e * x[n - 1];
        g[n - 1] += self.e * x[0];
        self.cost(x)
    }
}

fn problem() -> impl Strategy<Value = (Random, Vec<f64>)> {
    (1usize..8).prop_flat_map(|n| {
        (
            prop::collection::vec(0.1..5.0f64, n),
            prop::collection::vec(-3.0..3.0f64, n),
            prop::collection::vec(0.1..3.0f64, n),
            0.0..2.0f64,
            -1.0..1.0f64,
            prop::collection::vec((-2.0..0.0f64, 0.01..2.0f64), n),
            prop::collection::vec(0.0..1.0f64, n),
        )
            .prop_map(|(a, c, w, b, e, bounds, t)| {
                let lo: Vec<f64> = bounds.iter().map(|(l, _)| *l).collect();
                let hi: Vec<f64> = bounds.iter().map(|(l, d)| l + d).collect();
                let x0 = (0..lo.len())
                    .map(|i| lo[i] + t[i] * (hi[i] - lo[i]))
                    .collect();
                (
                    Random {
                        a,
                        c,
                        w,
                        b,
                        e,
                        lo,
                        hi,
                    },
                    x0,
                )
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Every backend stays in the box and never ends above its start; a backend whose own
    /// stopping test is a stationarity test claims convergence only at a stationary point, and
    /// whatever a backend claims, the harness's verification agrees with the scale-invariant
    /// stationarity measure
    /// (Nelder–Mead's simplex test is not a stationarity test: its claims are judged only there).
    #[test]
    fn backends_stay_feasible_and_their_claims_are_judged((p, x0) in problem()) {
        for kind in BackendKind::all() {
            let tol = 1e-6;
            let mut b = make_backend(&BackendSettings::default_for(kind)).unwrap();
            let mut x = vec![0.0; p.dim()];
            let st = b.solve(&p, &x0, &mut x).unwrap();
            for i in 0..p.dim() {
                prop_assert!(x[i] >= p.lo[i] && x[i] <= p.hi[i], "{}: x[{}] = {} outside [{}, {}]", kind, i, x[i], p.lo[i], p.hi[i]);
            }
            let mut g = vec![0.0; p.dim()];
            let f = p.cost_gradient(&x, &mut g);
            prop_assert!((f - st.objective).abs() <= 1e-9 * (1.0 + f.abs()));
            let mut r = vec![0.0; p.dim()];
            let scale = gradient_scale(&p, &mut r, &mut vec![0.0; p.dim()]);
            let pg = stationarity(&x, &g, &p.lo, &p.hi, scale);
            let v = mpcrl::solvers::verify(&p, &x, st.objective, tol, &mut g, &mut r);
            prop_assert_eq!(v.stationary, pg <= tol);
            if st.status == SolveStatus::Converged && kind != BackendKind::NELDER_MEAD {
                prop_assert!(v.verified, "{} claims convergence at projected gradient {}", kind, pg);
            }
            // never worse than the start
            prop_assert!(st.objective <= p.cost(&x0) + 1e-9 * (1.0 + p.cost(&x0).abs()), "{}: {} > start {}", kind, st.objective, p.cost(&x0));
        }
    }
}

/// The minimum of a convex draw (`b = 0`, |e| < 0.09 ≤ the curvatures), computed here
/// independently of every backend: the variables between the first and the last are separate
/// one-dimensional problems (cᵢ clamped to the box); the first and the last (coupled by e) are
/// a two-variable box QP, solved by trying each variable at its lower bound, free (its
/// gradient zero) or at its upper bound and keeping the best feasible candidate (the minimizer
/// is one of them).
fn convex_minimum(p: &Random) -> f64 {
    let n = p.a.len();
    let mut x: Vec<f64> = (0..n).map(|i| p.c[i].clamp(p.lo[i], p.hi[i])).collect();
    if n == 1 {
        // a(x − c)² + e x²
        x[0] = (p.a[0] * p.c[0] / (p.a[0] + p.e)).clamp(p.lo[0], p.hi[0]);
        return p.cost(&x);
    }
    let (i, j) = (0, n - 1);
    let mut best = f64::INFINITY;
    for si in 0..3 {
        for sj in 0..3 {
            // ∂/∂u: 2aᵢ(u − cᵢ) + e w = 0; ∂/∂w: 2aⱼ(w − cⱼ) + e u = 0
            let fixed = |s: usize, k: usize| match s {
                0 => Some(p.lo[k]),
                2 => Some(p.hi[k]),
                _ => None,
            };
            let (u, w) = match (fixed(si, i), fixed(sj, j)) {
                (Some(u), Some(w)) => (u, w),
                (Some(u), None) => (u, p.c[j] - p.e * u / (2.0 * p.a[j])),
                (None, Some(w)) => (p.c[i] - p.e * w / (2.0 * p.a[i]), w),
                (None, None) => {
                    // [2aᵢ e; e 2aⱼ] (u, w) = (2aᵢcᵢ, 2aⱼcⱼ)
                    let det = 4.0 * p.a[i] * p.a[j] - p.e * p.e;
                    let (r1, r2) = (2.0 * p.a[i] * p.c[i], 2.0 * p.a[j] * p.c[j]);
                    (
                        (2.0 * p.a[j] * r1 - p.e * r2) / det,
                        (2.0 * p.a[i] * r2 - p.e * r1) / det,
                    )
                }
            };
            if u < p.lo[i] || u > p.hi[i] || w < p.lo[j] || w > p.hi[j] {
                continue;
            }
            x[i] = u;
            x[j] = w;
            best = best.min(p.cost(&x));
        }
    }
    best
}

fn convex_problem() -> impl Strategy<Value = (Random, Vec<f64>)> {
    (problem(), -0.09..0.09f64).prop_map(|((mut p, x0), e)| {
        p.b = 0.0;
        p.e = e;
        (p, x0)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// On strictly convex draws every gradient-based backend that solves to convergence must
    /// converge, be verified by the harness and reach the independently computed minimum;
    /// Nelder–Mead and sqp-rti (one QP step a call) must not end below it.
    #[test]
    fn every_gradient_backend_converges_to_the_minimum_of_convex_draws((p, x0) in convex_problem()) {
        let fmin = convex_minimum(&p);
        prop_assert!(fmin.is_finite());
        for kind in BackendKind::all() {
            let mut b = make_backend(&BackendSettings::default_for(kind)).unwrap();
            let mut x = vec![0.0; p.dim()];
            let st = b.solve(&p, &x0, &mut x).unwrap();
            let f = p.cost(&x);
            prop_assert!(f >= fmin - 1e-9 * (1.0 + fmin.abs()), "{}: {} below the minimum {}", kind, f, fmin);
            // Nelder–Mead has no stationarity test; sqp-rti takes one QP step per call by design
            if kind == BackendKind::NELDER_MEAD || kind == BackendKind::SQP_RTI {
                continue;
            }
            let (mut g, mut r) = (vec![0.0; p.dim()], vec![0.0; p.dim()]);
            let v = mpcrl::solvers::verify(&p, &x, st.objective, 1e-6, &mut g, &mut r);
            prop_assert_eq!(&st.status, &SolveStatus::Converged, "{}", kind);
            prop_assert!(v.verified, "{}: not verified at {:?}", kind, x);
            prop_assert!(f - fmin <= 1e-6 * (1.0 + fmin.abs()), "{}: {} above the minimum {}", kind, f, fmin);
        }
    }
}
