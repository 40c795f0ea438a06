//! The measurements of the bench: warm medians, matched tolerances, closed loops, the
//! cost-gradient and replay timings.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use mpcrl_solvers::{BackendKind, BackendSettings, Nlp};

use crate::actor::{ActorProblem, ActorSpec, Controller};
use crate::cost::{Critic, Features};
use crate::critic::{TdCritic, TdSettings};
use crate::error::HarnessError;
use crate::model::Profile;
use crate::problem::ProblemFile;
use crate::replay::{self, Goal, ReplayConfig};
use crate::runner::{gap, SolveCounts, Stepper, StepperOptions, DEFAULT_STATIONARITY_TOL};
use crate::stats::median;

use super::targets::{find, judge, Metric, Section, TargetSpec};
use super::*;
use crate::results::bench::*;

/// Median warm-started step [s] of each configuration (a backend, with settings other than its
/// defaults when given) and its verdicts in the first pass, pooled over `passes` passes over the
/// replayed states (the first `max_steps`) at N = `n`, the configurations alternating pass by
/// pass.
pub(super) fn warm_medians(
    configs: &[(BackendKind, Option<BackendSettings>)],
    n: usize,
    max_steps: Option<usize>,
    passes: usize,
) -> Result<Vec<(f64, SolveCounts)>, HarnessError> {
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); configs.len()];
    let mut verdicts: Vec<Option<SolveCounts>> = vec![None; configs.len()];
    for _ in 0..passes.max(1) {
        for (((kind, settings), t), v) in configs.iter().zip(&mut times).zip(&mut verdicts) {
            let mut cfg = replay_config(&[*kind], n, max_steps, 0);
            cfg.settings = settings.iter().cloned().collect();
            let r = replay::run(Path::new(crate::dataset::EMBEDDED_NAME), &cfg)?;
            t.extend(r.steps.iter().map(|s| s.backends[kind].solve.solve_time_s));
            v.get_or_insert_with(|| r.summary[kind].solves.clone());
        }
    }
    Ok(times
        .iter()
        .zip(verdicts)
        .map(|(t, v)| (median(t), v.unwrap_or_default()))
        .collect())
}

/// The tolerance grid of the matched comparison (the setting each backend's registry entry
/// names: PANOC's `tolerance`, L-BFGS's `tol_stationary`), loosest first.
pub const TOLERANCES: [f64; 6] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8];

/// A backend whose median warm step in the first replay exceeds this [s] (Nelder–Mead, about
/// 20 ms) is timed in one pass and left out of the cold oracle solves and the growth sweep.
pub const SLOW_STEP_S: f64 = 5e-3;

/// The loosest tolerance of [`TOLERANCES`] at which the harness verifies every cold N = 12
/// oracle solve of backend `kind` at that tolerance, and the largest gap to the oracle's optimum
/// there: one rule for every backend compared, the harness's one verification (None when no case
/// has N = 12, the backend names no tolerance, or no tolerance passes).
pub(super) fn loosest_matched(
    cases: &[(ProblemFile, f64)],
    kind: BackendKind,
) -> Result<Matched, HarnessError> {
    let twelve: Vec<&(ProblemFile, f64)> = cases
        .iter()
        .filter(|c| c.0.spec.horizon_steps == 12)
        .collect();
    if twelve.is_empty() {
        return Ok(Matched::default());
    }
    for tol in TOLERANCES {
        let Some(opts) = with_tolerance(kind, tol) else {
            return Ok(Matched::default());
        };
        let mut worst = 0.0_f64;
        let mut passes = true;
        for (file, best) in &twelve {
            let mut st = Stepper::with_problem(file.problem(), &opts)?;
            let j = st.solve_from(file.problem().state(), &vec![0.0; file.problem().dim()]);
            if !j.verified() {
                passes = false;
                break;
            }
            worst = worst.max(gap(j.objective(), *best));
        }
        if passes {
            return Ok(Matched {
                tolerance: Some(tol),
                oracle_gap: Some(worst),
                ..Matched::default()
            });
        }
    }
    Ok(Matched::default())
}

pub(super) fn closed_loop(kind: BackendKind) -> Result<ClosedLoop, HarnessError> {
    let mut costs = Vec::new();
    let mut times = Vec::new();
    let mut solves = SolveCounts::default();
    for start in CLOSED_LOOP_STARTS {
        let raw = crate::episode::RawEpisode {
            controller: Some(Controller::Mpc),
            backend: Some(kind),
            horizon_steps: Some(12.0),
            start: Some(start.to_vec()),
            duration: Some(20.0),
            ..Default::default()
        };
        let cfg = raw.validate("bench closed loop")?;
        let r = crate::episode::run(&cfg)?;
        costs.push(r.accumulated_cost);
        times.extend(r.records.iter().map(|s| s.solve.solve_time_s));
        solves.merge(&r.solves);
    }
    Ok(ClosedLoop {
        total_cost: costs.iter().sum(),
        costs,
        latency_p50_s: median(&times),
        solves,
    })
}

/// The defaults of backend `kind` with its stopping tolerance (the setting its registry entry
/// names) at `tol`; None for a backend that names none.
pub(super) fn with_tolerance(kind: BackendKind, tol: f64) -> Option<StepperOptions> {
    let field = kind.tolerance_setting()?;
    let settings = BackendSettings::default_for(kind)
        .with(field, serde_json::Value::from(tol))
        .ok()?;
    Some(StepperOptions {
        settings,
        ..StepperOptions::defaults(kind)
    })
}

/// The actor problem every benchmark uses (paper limits, rcognita's weights, the oracle's critic
/// weights for RQL/SQL), at N actions.
pub fn spec(controller: Controller, n: usize) -> ActorSpec {
    crate::runner::actor_spec(
        controller,
        n,
        0.1,
        [1.0, 10.0, 1.0, 0.0, 0.0],
        1.0,
        Profile::Paper,
        Some(Critic {
            features: Features::Quadratic,
            theta: vec![
                2.0, 0.0, 0.0, 1.6, 0.0, 12.0, 2.4, -0.6, 0.0, 1.5, 0.0, 0.2, 0.5, 0.0, 0.05,
            ],
        }),
    )
}

/// The TD critic every benchmark updates: M = 10, 15 features, a full buffer of a plausible start.
pub fn filled_critic() -> TdCritic {
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let settings = TdSettings {
        features: Features::Quadratic,
        buffer: 10,
        gamma: 1.0,
        ridge: 100.0,
        bounds: None,
        max_weight: 1e6,
    };
    let mut critic = TdCritic::new(settings, w, Features::Quadratic.weights_of_running_cost(&w));
    for k in 0..10 {
        let s = k as f64 * 0.1;
        critic.push([
            -2.0 + 0.02 * s,
            -2.0 + 0.01 * s,
            0.1 * s,
            0.22,
            1.0 - 0.1 * s,
        ]);
    }
    critic
}

/// Median per-call time of `f` over `batches` batches of `reps` calls.
pub(super) fn time_per_call(batches: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t = Vec::with_capacity(batches);
    for _ in 0..batches {
        let t0 = Instant::now();
        for _ in 0..reps {
            f();
        }
        t.push(t0.elapsed().as_secs_f64() / reps as f64);
    }
    median(&t)
}

pub(super) fn cost_gradient_time(controller: Controller, n: usize) -> f64 {
    let p = ActorProblem::new(spec(controller, n), [-2.0, -2.0, 0.0]);
    let u: Vec<f64> = (0..p.dim())
        .map(|i| 0.1 * ((i as f64) * 0.7).sin())
        .collect();
    let mut g = vec![0.0; p.dim()];
    time_per_call(51, 2000, || {
        black_box(p.cost_gradient(black_box(&u), &mut g));
    })
}

pub(super) fn replay_config(
    backends: &[BackendKind],
    n: usize,
    max_steps: Option<usize>,
    cold_every: usize,
) -> ReplayConfig {
    ReplayConfig {
        controller: Controller::Mpc,
        backends: backends.to_vec(),
        horizon_steps: n,
        dt: 0.1,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        profile: Profile::Paper,
        goal: Goal::Pose([0.0; 3]),
        critic: None,
        prepare: Default::default(),
        max_steps,
        settings: Vec::new(),
        tol: DEFAULT_STATIONARITY_TOL,
        cold_every,
        faults: None,
    }
}

pub(super) fn replay_latency(
    backends: &[BackendKind],
    n: usize,
    max_steps: Option<usize>,
    cold_every: usize,
) -> Result<replay::ReplayResult, HarnessError> {
    let cfg = replay_config(backends, n, max_steps, cold_every);
    replay::run(Path::new(crate::dataset::EMBEDDED_NAME), &cfg)
}

/// The row of latency target `metric` (backend `k`, when a backend's) measured at `seconds`,
/// its text filled with `vars`.
pub(super) fn row(
    metric: Metric,
    k: Option<BackendKind>,
    seconds: f64,
    vars: &[(&str, &str)],
) -> Target {
    // a metric without a row of the table is reported without a bound
    let unbounded = TargetSpec {
        section: Section::Latency,
        backend: k,
        metric,
        n: None,
        bound: None,
        unit: Unit::Seconds,
        what: "{k}",
    };
    let t = find(Section::Latency, metric, k).unwrap_or(&unbounded);
    judge(t, k, None, Some(seconds), vars)
}
