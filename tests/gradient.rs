//! The exact gradient and Hessian against central finite differences, and the objective against
//! a direct transcription of the formulas in ../shared/oracle/README.md.

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{running_cost, Critic, Features};
use mpcrl::model::Limits;
use mpcrl::solvers::Nlp;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn random_problem(
    rng: &mut Xoshiro256PlusPlus,
    controller: Controller,
    n: usize,
    features: Features,
) -> ActorProblem {
    let weights = [0.0; 5].map(|_| rng.random_range(0.0..10.0));
    // indefinite critics, as TD learning can produce
    let theta: Vec<f64> = (0..features.len())
        .map(|_| rng.random_range(-5.0..5.0))
        .collect();
    let spec = ActorSpec {
        controller,
        horizon_steps: n,
        pred_step: rng.random_range(0.05..0.3),
        weights,
        gamma: rng.random_range(0.8..1.0),
        limits: Limits {
            v_max: 0.22,
            omega_max: 2.84,
        },
        critic: Some(Critic { features, theta }),
    };
    let state = [
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.1..3.1),
    ];
    ActorProblem::new(spec, state)
}

fn random_actions(rng: &mut Xoshiro256PlusPlus, p: &ActorProblem) -> Vec<f64> {
    (0..p.dim())
        .map(|i| rng.random_range(p.lower()[i]..p.upper()[i]))
        .collect()
}

#[test]
fn gradient_matches_central_differences() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let mut worst: f64 = 0.0;
    for controller in Controller::ALL {
        for features in [Features::Quadratic, Features::QuadNomix] {
            for n in 1..=24 {
                for _ in 0..3 {
                    let p = random_problem(&mut rng, controller, n, features);
                    let u = random_actions(&mut rng, &p);
                    let mut g = vec![0.0; p.dim()];
                    let f = p.cost_gradient(&u, &mut g);
                    assert!((f - p.cost(&u)).abs() <= 1e-12 * (1.0 + f.abs()));
                    let scale = g.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
                    for i in 0..p.dim() {
                        let eps = 1e-6;
                        let (mut up, mut dn) = (u.clone(), u.clone());
                        up[i] += eps;
                        dn[i] -= eps;
                        let fd = (p.cost(&up) - p.cost(&dn)) / (2.0 * eps);
                        let rel = (g[i] - fd).abs() / scale;
                        worst = worst.max(rel);
                        assert!(
                            rel < 1e-6,
                            "{controller} {features} N={n} i={i}: {} vs fd {fd} (rel {rel:.1e})",
                            g[i]
                        );
                    }
                }
            }
        }
    }
    eprintln!("worst relative gradient error {worst:.2e}");
}

#[test]
fn hessian_matches_differences_of_the_gradient() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    for controller in Controller::ALL {
        for n in [1, 2, 5, 12, 24] {
            let p = random_problem(&mut rng, controller, n, Features::Quadratic);
            let u = random_actions(&mut rng, &p);
            let d = p.dim();
            let mut h = vec![0.0; d * d];
            assert!(p.hessian(&u, &mut h));
            let scale = h.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
            let (mut gp, mut gm) = (vec![0.0; d], vec![0.0; d]);
            for j in 0..d {
                let eps = 1e-6;
                let (mut up, mut dn) = (u.clone(), u.clone());
                up[j] += eps;
                dn[j] -= eps;
                p.cost_gradient(&up, &mut gp);
                p.cost_gradient(&dn, &mut gm);
                for i in 0..d {
                    let fd = (gp[i] - gm[i]) / (2.0 * eps);
                    assert!(
                        (h[i * d + j] - fd).abs() / scale < 1e-6,
                        "{controller} N={n} H[{i},{j}] = {} vs {fd}",
                        h[i * d + j]
                    );
                }
            }
        }
    }
}

/// The objectives written out directly from the README's formulas, independently of the rollout.
fn direct_objective(p: &ActorProblem, u: &[f64]) -> f64 {
    let s = p.spec();
    let n = s.horizon_steps;
    let mut x = p.state();
    let mut xs = Vec::new();
    for k in 0..n {
        xs.push(x);
        x = [
            x[0] + s.pred_step * u[2 * k] * x[2].cos(),
            x[1] + s.pred_step * u[2 * k] * x[2].sin(),
            x[2] + s.pred_step * u[2 * k + 1],
        ];
    }
    let chi = |k: usize| [xs[k][0], xs[k][1], xs[k][2], u[2 * k], u[2 * k + 1]];
    let rho = |k: usize| running_cost(&s.weights, &chi(k));
    let q = |k: usize| {
        let c = s.critic.as_ref().unwrap();
        let c5 = chi(k);
        let mut phi = vec![0.0; c.features.len()];
        c.features.eval(&c5, &mut phi);
        phi.iter().zip(&c.theta).map(|(a, b)| a * b).sum::<f64>()
    };
    match s.controller {
        Controller::Mpc => (0..n).map(|k| s.gamma.powi(k as i32) * rho(k)).sum(),
        Controller::Rql => {
            (0..n - 1)
                .map(|k| s.gamma.powi(k as i32) * rho(k))
                .sum::<f64>()
                + q(n - 1)
        }
        Controller::Sql => (0..n).map(q).sum(),
    }
}

#[test]
fn objective_matches_the_formulas() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for controller in Controller::ALL {
        for n in [1, 2, 3, 12] {
            let p = random_problem(&mut rng, controller, n, Features::Quadratic);
            let u = random_actions(&mut rng, &p);
            let (a, b) = (p.cost(&u), direct_objective(&p, &u));
            assert!(
                (a - b).abs() <= 1e-10 * (1.0 + b.abs()),
                "{controller} N={n}: {a} vs {b}"
            );
        }
    }
}
