//! How often SQP and L-BFGS, both started from zero, end in different local optima of random
//! actor problems (N from 1 to 24, random states, weights and near-PSD critics).
//!
//! `cargo run --release --example local_optima`

use std::f64::consts::PI;

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::Limits;
use mpcrl::solvers::{make_backend, BackendKind, BackendSettings, Nlp};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn main() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut sqp = make_backend(&BackendSettings::default_for(BackendKind::SQP)).unwrap();
    let mut lbfgs = make_backend(&BackendSettings::default_for(BackendKind::LBFGS)).unwrap();
    let (mut sqp_worse, mut lbfgs_worse, mut sqp_conv, mut lbfgs_conv) = (0, 0, 0, 0);
    let trials = 300;
    for t in 0..trials {
        let controller = Controller::ALL[t % 3];
        let n = [1, 2, 3, 5, 8, 12, 16, 24][rng.random_range(0..8)];
        let mut theta = Features::Quadratic.weights_of_running_cost(&[1.0, 10.0, 1.0, 0.1, 0.1]);
        for v in theta.iter_mut() {
            *v += rng.random_range(-0.5..0.5);
        }
        let spec = ActorSpec {
            controller,
            horizon_steps: n,
            pred_step: rng.random_range(0.05..0.3),
            weights: [
                rng.random_range(0.5..10.0),
                rng.random_range(0.5..10.0),
                rng.random_range(0.0..2.0),
                0.0,
                0.0,
            ],
            gamma: rng.random_range(0.9..1.0),
            limits: Limits {
                v_max: 0.22,
                omega_max: if t % 2 == 0 { 2.48 } else { 2.84 },
            },
            critic: Some(Critic {
                features: Features::Quadratic,
                theta,
            }),
        };
        let state = [
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-PI..PI),
        ];
        let p = ActorProblem::new(spec, state);
        let x0 = vec![0.0; p.dim()];
        let (mut a, mut b) = (vec![0.0; p.dim()], vec![0.0; p.dim()]);
        let sa = sqp.solve(&p, &x0, &mut a).unwrap();
        let sb = lbfgs.solve(&p, &x0, &mut b).unwrap();
        sqp_conv += sa.status.is_converged() as usize;
        lbfgs_conv += sb.status.is_converged() as usize;
        let scale = sb.objective.abs().max(sa.objective.abs()).max(1.0);
        if (sa.objective - sb.objective) / scale > 1e-6 {
            sqp_worse += 1;
        }
        if (sb.objective - sa.objective) / scale > 1e-6 {
            lbfgs_worse += 1;
        }
    }
    println!("{trials} random problems: sqp converged {sqp_conv}, lbfgs converged {lbfgs_conv}");
    println!("sqp ended worse than lbfgs in {sqp_worse}, lbfgs worse than sqp in {lbfgs_worse}");
}
