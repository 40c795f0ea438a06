//! Property tests: the goal frame, the gradient, and every backend on random box-bounded problems.
#![allow(clippy::needless_range_loop)]

use std::f64::consts::PI;

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::{from_goal_frame, to_goal_frame, wrap_heading, Limits};
use mpcrl::solvers::{
    make_backend, projected_gradient_norm, BackendKind, BackendSettings, Nlp, SolveStatus,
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
    /// whatever a backend claims, the harness's verification agrees with the projected gradient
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
            let pg = projected_gradient_norm(&x, &g, &p.lo, &p.hi);
            let v = mpcrl::solvers::verify(&p, &x, st.objective, tol, &mut g);
            prop_assert_eq!(v.stationary, pg <= tol * (1.0 + f.abs()));
            if st.status == SolveStatus::Converged && kind != BackendKind::NELDER_MEAD {
                prop_assert!(v.verified, "{} claims convergence at projected gradient {}", kind, pg);
            }
            // never worse than the start
            prop_assert!(st.objective <= p.cost(&x0) + 1e-9 * (1.0 + p.cost(&x0).abs()), "{}: {} > start {}", kind, st.objective, p.cost(&x0));
        }
    }
}
