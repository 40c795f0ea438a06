//! The harness's verification cannot be fooled by the cost's scale: scaling the weights (and the
//! critic) by 10^k, k = −6…6, leaves every verdict of [`verify`] as it was, and a start out to
//! 1000 m from the goal leaves all-zero actions unverified while the solvers' optima verify.
//! (Before the stationarity test became scale-invariant, sqp and sqp-rti returned zero actions
//! as converged with the weights ×1e5 or a start 1000 m away, and the harness verified them.)

use std::f64::consts::PI;

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::Limits;
use mpcrl::solvers::{
    make_backend, verify, BackendKind, BackendSettings, Nlp, SolveStatus, Verification,
    DEFAULT_STATIONARITY_TOL,
};
use proptest::prelude::*;

const R: [f64; 5] = [1.0, 10.0, 1.0, 0.1, 0.1];

/// The actor problem of `controller` with the weights and the critic (Q̂ started at ρ) × `c`.
fn problem(controller: Controller, n: usize, c: f64, state: [f64; 3]) -> ActorProblem {
    let weights = R.map(|w| w * c);
    let critic = controller.uses_critic().then(|| Critic {
        features: Features::Quadratic,
        theta: Features::Quadratic.weights_of_running_cost(&weights),
    });
    let spec = ActorSpec {
        controller,
        horizon_steps: n,
        pred_step: 0.1,
        weights,
        gamma: 1.0,
        limits: Limits {
            v_max: 0.22,
            omega_max: 2.48,
        },
        critic,
    };
    ActorProblem::new(spec, state)
}

fn check(p: &ActorProblem, x: &[f64]) -> Verification {
    let (mut g, mut r) = (vec![0.0; p.dim()], vec![0.0; p.dim()]);
    verify(p, x, p.cost(x), DEFAULT_STATIONARITY_TOL, &mut g, &mut r)
}

fn solve(kind: BackendKind, p: &ActorProblem) -> (SolveStatus, Vec<f64>) {
    let mut b = make_backend(&BackendSettings::default_for(kind)).unwrap();
    let mut x = vec![0.0; p.dim()];
    let st = b.solve(p, &vec![0.0; p.dim()], &mut x).unwrap();
    (st.status, x)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// At zero actions, at a random point of the box and at the optima of sqp and L-BFGS (solved
    /// at scale 1), the verdict at every scale 10^k is the verdict at scale 1; a verdict within
    /// 1e-9 of the threshold is skipped, where rounding may decide. At a start ≥ 1 m zero
    /// actions never verify. (That optima do verify is the test below.)
    #[test]
    fn scaling_the_cost_never_changes_a_verdict(ctl in 0usize..3, n in 2usize..13,
            far in prop_oneof![0.05..3.0f64, 3.0..1000.0f64], bearing in -PI..PI, th in -PI..PI,
            seed in any::<u64>()) {
        let controller = Controller::ALL[ctl];
        let state = [far * bearing.cos(), far * bearing.sin(), th];
        let base = problem(controller, n, 1.0, state);
        let mut s = seed;
        let mut next = move || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0 };
        let random: Vec<f64> = (0..base.dim()).map(|i| base.upper()[i] * next()).collect();
        let mut points = vec![vec![0.0; base.dim()], random];
        for kind in [BackendKind::SQP, BackendKind::LBFGS] {
            points.push(solve(kind, &base).1);
        }
        for (i, x) in points.iter().enumerate() {
            let v0 = check(&base, x);
            if i == 0 && far >= 1.0 {
                prop_assert!(!v0.verified, "zero actions verified at {far} m: {v0:?}");
            }
            for k in -6..=6 {
                let scaled = problem(controller, n, 10f64.powi(k), state);
                let v = check(&scaled, x);
                let edge = (v0.stationarity / DEFAULT_STATIONARITY_TOL - 1.0).abs() < 1e-9;
                if !edge {
                    prop_assert_eq!(v.stationary, v0.stationary, "point {} at 10^{}: {:?} against {:?}", i, k, v, v0);
                    prop_assert_eq!(v.verified, v0.verified, "point {} at 10^{}: {:?} against {:?}", i, k, v, v0);
                }
                // the measure itself moves by rounding only (1e-10: 1e-4 of the tolerance)
                let moved = (v.stationarity - v0.stationarity).abs();
                prop_assert!(moved <= 1e-6 * v0.stationarity + 1e-10, "point {} at 10^{}: measure {} against {}", i, k, v.stationarity, v0.stationarity);
            }
        }
    }
}

/// The reported case, at weights ×1e5 and at a start 1000 m from the goal: sqp and sqp-rti no
/// longer claim convergence at zero actions, zero actions are not verified, and sqp's answer is
/// verified, moves the robot and costs less than standing still. The verified optima at scale 1
/// stay verified at ×1e5.
#[test]
fn a_scaled_cost_or_a_far_start_does_not_verify_standing_still() {
    for (c, state) in [
        (1e5, [-1.0, -1.0, 0.3]),
        (1.0, [-1000.0, 0.0, 0.0]),
        (1e5, [600.0, -800.0, 2.0]),
    ] {
        for controller in Controller::ALL {
            let p = problem(controller, 12, c, state);
            let zero = vec![0.0; p.dim()];
            let v = check(&p, &zero);
            assert!(
                !v.verified,
                "{controller:?} ×{c} at {state:?}: zero actions verified: {v:?}"
            );
            for kind in [BackendKind::SQP, BackendKind::SQP_RTI] {
                let (status, x) = solve(kind, &p);
                let moves = x.iter().any(|u| u.abs() > 1e-3);
                assert!(
                    moves || status != SolveStatus::Converged,
                    "{kind} {controller:?} ×{c}: converged at rest"
                );
                let v = check(&p, &x);
                assert!(!v.verified || moves, "{kind}: rest verified");
                if kind == BackendKind::SQP {
                    assert!(
                        v.verified,
                        "{controller:?} ×{c} at {state:?}: sqp not verified: {v:?}"
                    );
                    assert!(
                        p.cost(&x) < p.cost(&zero),
                        "{controller:?}: no better than rest"
                    );
                }
            }
        }
    }
    // the optimum at scale 1 from a usual start stays verified at ×1e5 and ×1e-5
    for controller in Controller::ALL {
        let state = [-1.0, -1.0, 0.3];
        let (_, x) = solve(BackendKind::SQP, &problem(controller, 12, 1.0, state));
        for c in [1.0, 1e5, 1e-5] {
            let v = check(&problem(controller, 12, c, state), &x);
            assert!(v.verified, "{controller:?} optimum at ×{c}: {v:?}");
        }
    }
}
