//! Criterion benches: actor cost+gradient per controller and horizon; actor solves per backend,
//! controller and horizon, cold (from zero) and warm (from the shifted previous solution, at the
//! next state); the 1.2 s horizon at fine prediction steps (N = 60 and 120, h = 1.2 s / N:
//! the stage-wise path of sqp and sqp-rti, and lbfgs), cold and warm; one TD critic update; one
//! closed-loop step. `cargo bench -- --test` runs each once.

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{
    criterion_group, criterion_main, BatchSize, BenchmarkGroup, BenchmarkId, Criterion,
};
use mpcrl::actor::{shift_warm_start, ActorProblem, Controller};
use mpcrl::bench::{filled_critic, spec};
use mpcrl::model::{euler_step, to_goal_frame};
use mpcrl::plant::{ModelPlant, Plant};
use mpcrl::solvers::{make_backend, BackendKind, BackendSettings, Nlp};

fn problem(controller: Controller, n: usize) -> ActorProblem {
    ActorProblem::new(spec(controller, n), [-2.0, -2.0, 0.0])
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

const BACKENDS: [BackendKind; 4] = [
    BackendKind::SQP,
    BackendKind::SQP_RTI,
    BackendKind::LBFGS,
    BackendKind::PANOC,
];

/// A backend's cold solve of `p` (from zero) and its warm one: the solution at the start,
/// shifted one stage, solved at the state one step `dt` later.
fn cold_and_warm(
    g: &mut BenchmarkGroup<'_, WallTime>,
    id: &str,
    kind: BackendKind,
    mut p: ActorProblem,
    dt: f64,
) {
    let mut backend = make_backend(&BackendSettings::default_for(kind)).unwrap();
    let x0 = vec![0.0; p.dim()];
    let mut x = vec![0.0; p.dim()];
    g.bench_function(BenchmarkId::new("cold", id), |b| {
        b.iter(|| black_box(backend.solve(&p, &x0, &mut x).unwrap()))
    });
    backend.solve(&p, &x0, &mut x).unwrap();
    let next = euler_step(p.state(), [x[0], x[1]], dt);
    let mut warm = x.clone();
    shift_warm_start(&x, &mut warm);
    p.set_state(next);
    g.bench_function(BenchmarkId::new("warm", id), |b| {
        b.iter(|| black_box(backend.solve(&p, &warm, &mut x).unwrap()))
    });
}

fn solves(c: &mut Criterion) {
    let mut g = c.benchmark_group("solve");
    for kind in BACKENDS {
        for controller in Controller::ALL {
            for n in [2, 12] {
                let id = format!("{}/{}/N{n}", kind.name(), controller.name());
                cold_and_warm(&mut g, &id, kind, problem(controller, n), 0.1);
            }
        }
    }
    g.finish();
}

/// MPC at 1.2 s with h = 1.2 s / N for N = 60 and 120: sqp and sqp-rti on the stage-wise
/// (Riccati) path, lbfgs beside them; cold from zero and warm (the shifted solution at the
/// state one step h later).
fn fine_steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("fine_steps");
    for n in [60, 120] {
        let h = 1.2 / n as f64;
        let mut s = spec(Controller::Mpc, n);
        s.pred_step = h;
        let p = ActorProblem::new(s.clone(), [-2.0, -2.0, 0.0]);
        let u: Vec<f64> = (0..p.dim())
            .map(|i| 0.1 * ((i as f64) * 0.7).sin())
            .collect();
        let mut grad = vec![0.0; p.dim()];
        g.bench_function(
            BenchmarkId::new("cost_gradient", format!("mpc/N{n}")),
            |b| b.iter(|| black_box(p.cost_gradient(black_box(&u), &mut grad))),
        );
        for kind in [BackendKind::SQP, BackendKind::SQP_RTI, BackendKind::LBFGS] {
            let id = format!("{}/mpc/N{n}", kind.name());
            let p = ActorProblem::new(s.clone(), [-2.0, -2.0, 0.0]);
            cold_and_warm(&mut g, &id, kind, p, h);
        }
    }
    g.finish();
}

fn critic_update(c: &mut Criterion) {
    let mut critic = filled_critic();
    c.bench_function("critic_update/M10/quadratic", |b| {
        b.iter(|| black_box(critic.update()))
    });
}

fn closed_loop_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop_step");
    for kind in [BackendKind::SQP, BackendKind::PANOC] {
        g.bench_function(BenchmarkId::new(kind.name(), "mpc/N12"), |b| {
            b.iter_batched(
                || {
                    let p = problem(Controller::Mpc, 12);
                    let backend = make_backend(&BackendSettings::default_for(kind)).unwrap();
                    let plant = ModelPlant::new([-2.0, -2.0, 0.0], [0.005, 0.01], 0.05, 1);
                    (p, backend, plant, vec![0.0; 24], vec![0.0; 24])
                },
                |(mut p, mut backend, mut plant, warm, mut x)| {
                    p.set_state(to_goal_frame(plant.observe(), [0.0; 3]));
                    backend.solve(&p, &warm, &mut x).unwrap();
                    plant.apply([x[0], x[1]], 0.1);
                    black_box(plant.pose())
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500)).sample_size(30);
    targets = cost_gradient, solves, fine_steps, critic_update, closed_loop_step
}
criterion_main!(benches);
