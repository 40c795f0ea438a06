//! Criterion benches: actor cost+gradient per controller and horizon, and one warm-started
//! actor solve per backend. `cargo bench -- --test` runs each once as a smoke test.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::Profile;
use mpcrl::solvers::{make_backend, BackendKind, BackendSettings, Nlp};

fn problem(controller: Controller, n: usize) -> ActorProblem {
    let theta = vec![
        2.0, 0.0, 0.0, 1.6, 0.0, 12.0, 2.4, -0.6, 0.0, 1.5, 0.0, 0.2, 0.5, 0.0, 0.05,
    ];
    let spec = ActorSpec {
        controller,
        horizon_steps: n,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        limits: Profile::Paper.limits(),
        critic: controller.uses_critic().then_some(Critic {
            features: Features::Quadratic,
            theta,
        }),
    };
    ActorProblem::new(spec, [-2.0, -2.0, 0.0])
}

fn cost_gradient(c: &mut Criterion) {
    let mut g = c.benchmark_group("cost_gradient");
    for controller in Controller::ALL {
        for n in [2, 6, 12, 24] {
            let p = problem(controller, n);
            let u: Vec<f64> = (0..p.dim())
                .map(|i| 0.1 * ((i as f64) * 0.7).sin())
                .collect();
            let mut grad = vec![0.0; p.dim()];
            g.bench_with_input(BenchmarkId::new(controller.name(), n), &n, |b, _| {
                b.iter(|| black_box(p.cost_gradient(black_box(&u), &mut grad)))
            });
        }
    }
    g.finish();
}

fn solve_cold(c: &mut Criterion) {
    let mut g = c.benchmark_group("solve_cold_n12");
    for kind in [BackendKind::Sqp, BackendKind::Lbfgs] {
        for controller in Controller::ALL {
            let p = problem(controller, 12);
            let mut backend = make_backend(&BackendSettings::default_for(kind)).unwrap();
            let x0 = vec![0.0; p.dim()];
            let mut x = vec![0.0; p.dim()];
            g.bench_with_input(
                BenchmarkId::new(kind.name(), controller.name()),
                &0,
                |b, _| b.iter(|| black_box(backend.solve(&p, &x0, &mut x).unwrap())),
            );
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    targets = cost_gradient, solve_cold
}
criterion_main!(benches);
