//! `mpcrl bench`: the latency targets, measured in one run.
//!
//! - cost+gradient of the actor per controller at N = 12 (median of batches);
//! - per-step latency of every backend warm-started in closed loop: the states of the embedded
//!   dataset replayed (identical states for every backend), MPC at N = 12, with the share of
//!   steps whose objective is within 1e-6 relative of the best backend's;
//! - one TD critic update (M = 10, 15 features);
//! - cold solves from zero of the oracle cases (../shared/oracle/cases.json), per case and backend;
//! - growth with the horizon: N = 2 … 48, the replay's median latency and cost+gradient time,
//!   with the exponent of a least-squares fit latency ∝ N^p;
//! - the long horizon (N = 12): PANOC at its defaults and at a tolerance matched to the harness's
//!   verification (the loosest of a grid at which every cold oracle solve is verified), cold and
//!   warm, and closed-loop MPC episodes per SQP variant (sqp-rti's cost against sqp's).

mod markdown;

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use mpcrl_solvers::{BackendKind, BackendSettings, LbfgsSettings, Nlp, PanocSettings};
use serde::{Deserialize, Serialize};

pub use markdown::{markdown, scaling_figure};

use crate::accuracy::{self, ColdSolve, EqualAccuracy};
use crate::actor::{ActorProblem, ActorSpec, Controller};
use crate::cost::{Critic, Features};
use crate::critic::{TdCritic, TdSettings};
use crate::environment::{digest_path, Environment, Provenance};
use crate::error::HarnessError;
use crate::model::Profile;
use crate::problem::{parse_json, InputError, ProblemFile, RawProblem};
use crate::replay::{self, Goal, ReplayConfig};
use crate::runner::{gap, SolveCounts, Stepper, StepperOptions, DEFAULT_STATIONARITY_TOL};
use crate::stats::median;

/// A measured figure against its target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What.
    pub what: String,
    /// Target [s] (None: no target, reported for comparison).
    pub target_s: Option<f64>,
    /// Measured median [s].
    pub measured_s: f64,
    /// Whether the target is met.
    pub met: Option<bool>,
    /// Share of solves within 1e-6 relative of the best objective (solver rows).
    pub within_1e6: Option<f64>,
    /// The backend of a solver row.
    #[serde(default)]
    pub backend: Option<BackendKind>,
    /// Claimed statuses and the harness's verdicts over the solves of a solver row.
    #[serde(default)]
    pub solves: Option<SolveCounts>,
}

/// Cold solves of one oracle case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseTiming {
    /// Case index in cases.json.
    pub case: usize,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// IPOPT's wall median from cases.json (for orientation; the peer script measures it anew).
    pub ipopt_file_median_s: f64,
    /// Median cold solve time per backend [s].
    pub median_s: BTreeMap<BackendKind, f64>,
    /// Relative objective error to the oracle per backend.
    pub rel_error: BTreeMap<BackendKind, f64>,
    /// Whether the harness verified the backend's solve.
    pub verified: BTreeMap<BackendKind, bool>,
}

/// One horizon of the scaling sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalingPoint {
    /// N.
    pub n: usize,
    /// cost+gradient median [s].
    pub cost_gradient_s: f64,
    /// Median warm-started per-step latency per backend [s].
    pub latency_s: BTreeMap<BackendKind, f64>,
}

/// The benchmark result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bench {
    /// Environment.
    pub environment: Environment,
    /// The inputs' digests: the embedded dataset replayed, the oracle file (`problems`).
    pub provenance: Provenance,
    /// The harness's relative stationarity tolerance.
    pub stationarity_tol: f64,
    /// The targets.
    pub targets: Vec<Target>,
    /// Cold solves of the oracle cases (empty without ../shared).
    pub cases: Vec<CaseTiming>,
    /// Claimed statuses and verdicts of the cold oracle solves per backend.
    pub case_solves: BTreeMap<BackendKind, SolveCounts>,
    /// Comparisons at equal accuracy: oracle cases per N (best known = the oracle's), replayed
    /// states at N = 12.
    pub accuracy: Vec<EqualAccuracy>,
    /// Scaling sweep.
    pub scaling: Vec<ScalingPoint>,
    /// Fitted exponent p of latency ∝ N^p per backend, and for cost+gradient.
    pub exponents: BTreeMap<String, f64>,
    /// The long horizon: PANOC at a matched tolerance, closed-loop costs.
    pub long_horizon: LongHorizon,
}

/// PANOC at a tolerance matched to the harness's verification, and closed-loop episodes, at
/// N = 12.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LongHorizon {
    /// PANOC tolerances tried, loosest first.
    pub panoc_tolerances: Vec<f64>,
    /// The loosest of them at which every cold N = 12 oracle solve is verified and within
    /// [`MATCH_GAP`] of the oracle's optimum (None without the oracle cases, or when none is).
    pub panoc_matched_tolerance: Option<f64>,
    /// PANOC at the matched tolerance: median over the N = 12 oracle cases of the per-case
    /// median cold solve [s].
    pub panoc_matched_cold_s: Option<f64>,
    /// The harness's verdict on those cold solves.
    pub panoc_matched_cold_solves: Option<SolveCounts>,
    /// PANOC at the matched tolerance: median warm-started step over the replayed states, pooled
    /// over [`WARM_PASSES`] passes [s].
    pub panoc_matched_warm_s: Option<f64>,
    /// The harness's verdict on those warm solves.
    pub panoc_matched_warm_solves: Option<SolveCounts>,
    /// L-BFGS's `tol_stationary` chosen by the same rule over the same grid, so that neither
    /// side of the comparison is held to a tighter tolerance than it needs (None as above).
    #[serde(default)]
    pub lbfgs_matched_tolerance: Option<f64>,
    /// L-BFGS at its matched tolerance, cold: as `panoc_matched_cold_s` [s].
    #[serde(default)]
    pub lbfgs_matched_cold_s: Option<f64>,
    /// The harness's verdict on those cold solves.
    #[serde(default)]
    pub lbfgs_matched_cold_solves: Option<SolveCounts>,
    /// L-BFGS at its matched tolerance, warm: as `panoc_matched_warm_s` [s].
    #[serde(default)]
    pub lbfgs_matched_warm_s: Option<f64>,
    /// The harness's verdict on those warm solves.
    #[serde(default)]
    pub lbfgs_matched_warm_solves: Option<SolveCounts>,
    /// Closed-loop MPC episodes (N = 12, δ = h = 0.1 s, 20 s, model plant) from the paper
    /// protocol's four starts, per backend.
    pub closed_loop: BTreeMap<BackendKind, ClosedLoop>,
}

/// Closed-loop episodes of one backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// Accumulated cost per start.
    pub costs: Vec<f64>,
    /// Their sum.
    pub total_cost: f64,
    /// Median step latency over all episodes [s].
    pub latency_p50_s: f64,
    /// Claimed statuses and verdicts over all steps.
    pub solves: SolveCounts,
}

/// The starts of the closed-loop episodes (those of `experiments/paper.toml`).
pub const CLOSED_LOOP_STARTS: [[f64; 3]; 4] = [
    [-2.0, -2.0, 0.0],
    [2.0, -2.0, std::f64::consts::FRAC_PI_2],
    [-2.0, 2.0, -std::f64::consts::FRAC_PI_2],
    [2.0, 2.0, std::f64::consts::PI],
];

/// Passes over the replayed states behind each warm-step median (sqp, sqp-rti, lbfgs, PANOC at
/// its defaults and at the matched tolerance; Nelder–Mead, at about 20 ms a step, is timed in one
/// pass): the configurations take turns pass by pass and the median is taken over the step times
/// of all passes, so that a burst of load on a shared machine lasting one backend's pass
/// (100–800 ms) cannot fall on one backend alone.
pub const WARM_PASSES: usize = 7;

/// Passes over the first 100 replayed states behind each point of the growth sweep (as
/// [`WARM_PASSES`]: the backends take turns, the median pools all passes).
pub const SCALING_PASSES: usize = 3;

/// Median warm-started step [s] of each configuration (a backend, with settings other than its
/// defaults when given) and its verdicts in the first pass, pooled over `passes` passes over the
/// replayed states (the first `max_steps`) at N = `n`, the configurations alternating pass by
/// pass.
fn warm_medians(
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
            t.extend(r.steps.iter().map(|s| s.backends[kind].solve_time_s));
            v.get_or_insert_with(|| r.summary[kind].solves.clone());
        }
    }
    Ok(times
        .iter()
        .zip(verdicts)
        .map(|(t, v)| (median(t), v.unwrap_or_default()))
        .collect())
}

/// The tolerance grid of the matched comparison (PANOC's `tolerance`, L-BFGS's
/// `tol_stationary`), loosest first.
pub const PANOC_TOLERANCES: [f64; 6] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8];

/// The largest relative gap to the oracle's optimum (`(J − J*)/max(1, |J*|)`) that a matched
/// tolerance allows on every cold N = 12 oracle case: the accuracy at which issue 10 compares
/// speeds.
pub const MATCH_GAP: f64 = 1e-6;

/// The loosest tolerance of [`PANOC_TOLERANCES`] at which every cold N = 12 oracle solve with
/// `opts(tolerance)` is verified by the harness and within [`MATCH_GAP`] of the oracle's
/// optimum: one rule for every backend compared (None when no case has N = 12 or no
/// tolerance passes).
fn loosest_matched(
    cases: &[(ProblemFile, f64)],
    opts: impl Fn(f64) -> StepperOptions,
) -> Result<Option<f64>, HarnessError> {
    let twelve: Vec<&(ProblemFile, f64)> = cases
        .iter()
        .filter(|c| c.0.spec.horizon_steps == 12)
        .collect();
    if twelve.is_empty() {
        return Ok(None);
    }
    for tol in PANOC_TOLERANCES {
        let mut passes = true;
        for (file, best) in &twelve {
            let mut st = Stepper::with_problem(file.problem(), &opts(tol))?;
            let j = st.solve_from(file.problem().state(), &vec![0.0; file.problem().dim()]);
            if !(j.verified() && gap(j.objective(), *best) <= MATCH_GAP) {
                passes = false;
                break;
            }
        }
        if passes {
            return Ok(Some(tol));
        }
    }
    Ok(None)
}

fn closed_loop(kind: BackendKind) -> Result<ClosedLoop, HarnessError> {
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
        times.extend(r.records.iter().map(|s| s.solve_time_s));
        solves.merge(&r.solves);
    }
    Ok(ClosedLoop {
        total_cost: costs.iter().sum(),
        costs,
        latency_p50_s: median(&times),
        solves,
    })
}

fn panoc_with(tolerance: f64) -> StepperOptions {
    StepperOptions {
        settings: BackendSettings::Panoc(PanocSettings {
            tolerance,
            ..PanocSettings::default()
        }),
        ..StepperOptions::defaults(BackendKind::Panoc)
    }
}

fn lbfgs_with(tol_stationary: f64) -> StepperOptions {
    StepperOptions {
        settings: BackendSettings::Lbfgs(LbfgsSettings {
            tol_stationary,
            ..LbfgsSettings::default()
        }),
        ..StepperOptions::defaults(BackendKind::Lbfgs)
    }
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
fn time_per_call(batches: usize, reps: usize, mut f: impl FnMut()) -> f64 {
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

fn cost_gradient_time(controller: Controller, n: usize) -> f64 {
    let p = ActorProblem::new(spec(controller, n), [-2.0, -2.0, 0.0]);
    let u: Vec<f64> = (0..p.dim())
        .map(|i| 0.1 * ((i as f64) * 0.7).sin())
        .collect();
    let mut g = vec![0.0; p.dim()];
    time_per_call(51, 2000, || {
        black_box(p.cost_gradient(black_box(&u), &mut g));
    })
}

fn replay_config(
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

fn replay_latency(
    backends: &[BackendKind],
    n: usize,
    max_steps: Option<usize>,
    cold_every: usize,
) -> Result<replay::ReplayResult, HarnessError> {
    let cfg = replay_config(backends, n, max_steps, cold_every);
    replay::run(Path::new(crate::dataset::EMBEDDED_NAME), &cfg)
}

/// The targets of issue 5, per backend.
fn target_of(kind: BackendKind) -> Option<f64> {
    match kind {
        BackendKind::Sqp => Some(500e-6),
        BackendKind::Lbfgs => Some(150e-6),
        _ => None,
    }
}

fn row(what: String, target_s: Option<f64>, measured_s: f64) -> Target {
    Target {
        what,
        target_s,
        measured_s,
        met: target_s.map(|t| measured_s <= t),
        within_1e6: None,
        backend: None,
        solves: None,
    }
}

#[derive(Deserialize)]
struct Case {
    problem: RawProblem,
    best_objective: f64,
    ipopt_wall_median_s: f64,
}

#[derive(Deserialize)]
struct Cases {
    cases: Vec<Case>,
}

fn load_cases(path: &Path) -> Result<Vec<(ProblemFile, f64)>, HarnessError> {
    let text = crate::problem::read_text(path)?;
    let all: Cases = parse_json(&path.display().to_string(), &text)?;
    let mut out = Vec::with_capacity(all.cases.len());
    for (i, c) in all.cases.into_iter().enumerate() {
        let file = ProblemFile::validate(&format!("{} case {i}", path.display()), c.problem)?;
        out.push((file, c.best_objective));
    }
    Ok(out)
}

/// A backend at its matched tolerance, timed with the oracle cases: the median over the N = 12
/// cases of the per-case median cold solve [s], and the verdicts.
#[derive(Default)]
struct MatchedCold {
    median_s: f64,
    solves: SolveCounts,
}

/// Cold solves of the oracle cases: timing rows, verdicts, and the comparison at equal accuracy
/// per N with the oracle's optimum as the best known; the `matched` configurations (backends at
/// their matched tolerances) too on the N = 12 cases, one result each. Each case's `repeat` timed solves go round-robin over the backends
/// (one solve of each in turn), so that a burst of load on a shared machine falls on all of
/// them alike.
#[allow(clippy::type_complexity)]
fn oracle_cases(
    path: &Path,
    repeat: usize,
    matched: &[StepperOptions],
) -> Result<
    (
        Vec<CaseTiming>,
        BTreeMap<BackendKind, SolveCounts>,
        Vec<EqualAccuracy>,
        Vec<MatchedCold>,
    ),
    HarnessError,
> {
    let text = crate::problem::read_text(path)?;
    let all: Cases = parse_json(&path.display().to_string(), &text)?;
    let kinds = [BackendKind::Sqp, BackendKind::Lbfgs, BackendKind::Panoc];
    let mut rows = Vec::new();
    let mut counts: BTreeMap<BackendKind, SolveCounts> = BTreeMap::new();
    let mut sets: BTreeMap<usize, (Vec<BTreeMap<BackendKind, ColdSolve>>, Vec<f64>)> =
        BTreeMap::new();
    let mut matched_medians: Vec<Vec<f64>> = vec![Vec::new(); matched.len()];
    let mut matched_counts: Vec<SolveCounts> = vec![SolveCounts::default(); matched.len()];
    for (i, c) in all.cases.into_iter().enumerate() {
        let file = ProblemFile::validate(&format!("{} case {i}", path.display()), c.problem)?;
        let state = file.problem().state();
        let mut steppers = Vec::new();
        for &k in &kinds {
            steppers.push(Stepper::with_problem(
                file.problem(),
                &StepperOptions::defaults(k),
            )?);
        }
        let twelve = file.spec.horizon_steps == 12;
        if twelve {
            for opts in matched {
                steppers.push(Stepper::with_problem(file.problem(), opts)?);
            }
        }
        let x0 = vec![0.0; file.problem().dim()];
        let mut times = vec![Vec::with_capacity(repeat); steppers.len()];
        let mut last = Vec::new();
        for _ in 0..repeat.max(1) {
            last.clear();
            for (st, t) in steppers.iter_mut().zip(times.iter_mut()) {
                let j = st.solve_from(state, &x0);
                t.push(j.time_s);
                last.push(j);
            }
        }
        let (mut med, mut err, mut ver) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
        let mut cold = BTreeMap::new();
        for (idx, &k) in kinds.iter().enumerate() {
            let j = &last[idx];
            counts.entry(k).or_default().add(j);
            med.insert(k, median(&times[idx]));
            err.insert(k, gap(j.objective(), c.best_objective));
            ver.insert(k, j.verified());
            let (judged, trace) = steppers[idx].traced_cold(state);
            cold.insert(k, ColdSolve { judged, trace });
        }
        if twelve {
            for (m, (meds, cnt)) in matched_medians
                .iter_mut()
                .zip(&mut matched_counts)
                .enumerate()
            {
                cnt.add(&last[kinds.len() + m]);
                meds.push(median(&times[kinds.len() + m]));
            }
        }
        let set = sets.entry(file.spec.horizon_steps).or_default();
        set.0.push(cold);
        set.1.push(c.best_objective);
        rows.push(CaseTiming {
            case: i,
            controller: file.spec.controller,
            horizon_steps: file.spec.horizon_steps,
            ipopt_file_median_s: c.ipopt_wall_median_s,
            median_s: med,
            rel_error: err,
            verified: ver,
        });
    }
    let matched = matched_medians
        .iter()
        .zip(matched_counts)
        .map(|(meds, solves)| MatchedCold {
            median_s: if meds.is_empty() {
                f64::NAN
            } else {
                median(meds)
            },
            solves,
        })
        .collect();
    let acc = sets
        .into_iter()
        .map(|(n, (problems, best))| {
            let reps = accuracy::representative(problems.len());
            accuracy::compare(
                format!("oracle_n{n}"),
                format!("oracle cases, N = {n} (cold; best known = IPOPT's optimum)"),
                &problems,
                Some(&best),
                0.1,
                &reps,
            )
        })
        .collect();
    Ok((rows, counts, acc, matched))
}

/// Runs the benchmark. `cases` is the oracle file when present.
pub fn run(
    cases: Option<&Path>,
    repeat: usize,
    scaling_ns: &[usize],
) -> Result<Bench, HarnessError> {
    let backends = [
        BackendKind::Sqp,
        BackendKind::SqpRti,
        BackendKind::Lbfgs,
        BackendKind::Panoc,
        BackendKind::NelderMead,
    ];
    let mut targets = Vec::new();
    for c in Controller::ALL {
        let t = cost_gradient_time(c, 12);
        targets.push(row(format!("cost+gradient, {c}, N = 12"), Some(1e-6), t));
    }
    {
        let p = ActorProblem::new(spec(Controller::Mpc, 12), [-2.0, -2.0, 0.0]);
        let u: Vec<f64> = (0..p.dim())
            .map(|i| 0.1 * ((i as f64) * 0.7).sin())
            .collect();
        let mut h = vec![0.0; p.dim() * p.dim()];
        let t = time_per_call(31, 200, || {
            black_box(p.hessian(black_box(&u), &mut h));
        });
        targets.push(row(
            "exact Hessian (dual numbers over the adjoint), MPC, N = 12".into(),
            None,
            t,
        ));
        let state = p.state();
        let mut rti = Stepper::with_problem(p, &StepperOptions::defaults(BackendKind::SqpRti))?;
        let t = time_per_call(31, 50, || {
            black_box(rti.solve_from(state, &u));
        });
        targets.push(row(
            "one SQP iteration (Hessian, regularisation, Clarabel QP, line search), N = 12".into(),
            None,
            t,
        ));
    }
    let res = replay_latency(&backends, 12, None, 10)?;
    for k in backends {
        let s = &res.summary[&k];
        let within = res
            .steps
            .iter()
            .filter(|st| st.backends[&k].gap <= 1e-6)
            .count() as f64
            / res.steps.len() as f64;
        let mut r = row(
            format!(
                "{} per step, MPC N = 12, warm-started, {} replayed states",
                k.name(),
                res.steps.len()
            ),
            target_of(k),
            s.latency_s.p50,
        );
        r.within_1e6 = Some(within);
        r.backend = Some(k);
        r.solves = Some(s.solves.clone());
        targets.push(r);
    }
    // critic update, M = 10
    let mut critic = filled_critic();
    let t = time_per_call(51, 200, || {
        black_box(critic.update());
    });
    targets.push(row(
        "critic update, M = 10, 15 features".into(),
        Some(20e-6),
        t,
    ));

    let mut long_horizon = LongHorizon {
        panoc_tolerances: PANOC_TOLERANCES.to_vec(),
        panoc_matched_tolerance: None,
        panoc_matched_cold_s: None,
        panoc_matched_cold_solves: None,
        panoc_matched_warm_s: None,
        panoc_matched_warm_solves: None,
        lbfgs_matched_tolerance: None,
        lbfgs_matched_cold_s: None,
        lbfgs_matched_cold_solves: None,
        lbfgs_matched_warm_s: None,
        lbfgs_matched_warm_solves: None,
        closed_loop: BTreeMap::new(),
    };
    if let Some(path) = cases {
        let all = load_cases(path)?;
        long_horizon.panoc_matched_tolerance = loosest_matched(&all, panoc_with)?;
        long_horizon.lbfgs_matched_tolerance = loosest_matched(&all, lbfgs_with)?;
    }
    // the warm-step medians of the timed backends, pooled over passes taken in turn (the
    // verdicts and gaps above stay those of the first replay, all backends at each state)
    let mut configs: Vec<(BackendKind, Option<BackendSettings>)> = [
        BackendKind::Sqp,
        BackendKind::SqpRti,
        BackendKind::Lbfgs,
        BackendKind::Panoc,
    ]
    .into_iter()
    .map(|k| (k, None))
    .collect();
    if let Some(tol) = long_horizon.panoc_matched_tolerance {
        configs.push((BackendKind::Panoc, Some(panoc_with(tol).settings)));
    }
    if let Some(tol) = long_horizon.lbfgs_matched_tolerance {
        configs.push((BackendKind::Lbfgs, Some(lbfgs_with(tol).settings)));
    }
    let medians = warm_medians(&configs, 12, None, WARM_PASSES)?;
    for ((kind, settings), (m, verdicts)) in configs.iter().zip(medians) {
        if settings.is_some() {
            if *kind == BackendKind::Panoc {
                long_horizon.panoc_matched_warm_s = Some(m);
                long_horizon.panoc_matched_warm_solves = Some(verdicts);
            } else {
                long_horizon.lbfgs_matched_warm_s = Some(m);
                long_horizon.lbfgs_matched_warm_solves = Some(verdicts);
            }
            continue;
        }
        for r in targets.iter_mut().filter(|r| r.backend == Some(*kind)) {
            r.measured_s = m;
            r.met = r.target_s.map(|t| m <= t);
        }
    }
    for k in [BackendKind::Sqp, BackendKind::SqpRti] {
        long_horizon.closed_loop.insert(k, closed_loop(k)?);
    }

    let mut accuracy = Vec::new();
    let (case_rows, case_solves, cases_file) = match cases {
        Some(path) => {
            let panoc = long_horizon.panoc_matched_tolerance.map(panoc_with);
            let lbfgs = long_horizon.lbfgs_matched_tolerance.map(lbfgs_with);
            let extra: Vec<StepperOptions> = panoc.iter().chain(&lbfgs).cloned().collect();
            let (rows, counts, acc, matched) = oracle_cases(path, repeat, &extra)?;
            let mut matched = matched.into_iter();
            if panoc.is_some() {
                let m = matched.next().unwrap_or_default();
                long_horizon.panoc_matched_cold_s = Some(m.median_s);
                long_horizon.panoc_matched_cold_solves = Some(m.solves);
            }
            if lbfgs.is_some() {
                let m = matched.next().unwrap_or_default();
                long_horizon.lbfgs_matched_cold_s = Some(m.median_s);
                long_horizon.lbfgs_matched_cold_solves = Some(m.solves);
            }
            accuracy.extend(acc);
            (rows, counts, Some(digest_path(path)?))
        }
        None => (Vec::new(), BTreeMap::new(), None),
    };
    accuracy.extend(res.accuracy.clone());

    let scaled = [
        BackendKind::Sqp,
        BackendKind::SqpRti,
        BackendKind::Lbfgs,
        BackendKind::Panoc,
    ];
    let mut scaling = Vec::new();
    let scaled_configs: Vec<(BackendKind, Option<BackendSettings>)> =
        scaled.iter().map(|k| (*k, None)).collect();
    for &n in scaling_ns {
        let medians = warm_medians(&scaled_configs, n, Some(100), SCALING_PASSES)?;
        scaling.push(ScalingPoint {
            n,
            cost_gradient_s: cost_gradient_time(Controller::Mpc, n),
            latency_s: scaled
                .iter()
                .zip(medians)
                .map(|(k, (m, _))| (*k, m))
                .collect(),
        });
    }
    let fit = |ys: Vec<f64>| -> f64 {
        let pts: Vec<(f64, f64)> = scaling
            .iter()
            .zip(ys)
            .map(|(s, y)| ((s.n as f64).ln(), y.ln()))
            .collect();
        let m = pts.len() as f64;
        let (sx, sy) = (
            pts.iter().map(|p| p.0).sum::<f64>() / m,
            pts.iter().map(|p| p.1).sum::<f64>() / m,
        );
        let num: f64 = pts.iter().map(|p| (p.0 - sx) * (p.1 - sy)).sum();
        let den: f64 = pts.iter().map(|p| (p.0 - sx).powi(2)).sum();
        num / den
    };
    let mut exponents = BTreeMap::new();
    if scaling.len() >= 2 {
        exponents.insert(
            "cost+gradient".to_string(),
            fit(scaling.iter().map(|s| s.cost_gradient_s).collect()),
        );
        for k in scaled {
            exponents.insert(
                k.name().to_string(),
                fit(scaling.iter().map(|s| s.latency_s[&k]).collect()),
            );
        }
    }
    Ok(Bench {
        environment: crate::environment::environment(1),
        provenance: Provenance {
            experiment: None,
            datasets: vec![res.dataset.digest.clone()],
            problems: cases_file.into_iter().collect(),
        },
        stationarity_tol: DEFAULT_STATIONARITY_TOL,
        targets,
        cases: case_rows,
        case_solves,
        accuracy,
        scaling,
        exponents,
        long_horizon,
    })
}

/// The oracle cases of the shared folder (`../shared/oracle/cases.json` beside the crate), when
/// present.
pub fn default_cases() -> Option<std::path::PathBuf> {
    let p =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/oracle/cases.json");
    p.exists().then_some(p)
}

impl Bench {
    /// Checks a bench result read back (`report page`): every case times the same backends as
    /// the first, every scaling point the same as the first; `origin` names the file.
    pub fn check(&self, origin: &str) -> Result<(), InputError> {
        if let Some(first) = self.cases.first() {
            let keys: Vec<_> = first.median_s.keys().collect();
            if let Some((i, c)) = self
                .cases
                .iter()
                .enumerate()
                .find(|(_, c)| c.median_s.keys().collect::<Vec<_>>() != keys)
            {
                return Err(InputError::field(
                    origin,
                    format!("cases[{i}].median_s"),
                    format!(
                        "case {} times other backends than the first case ({keys:?})",
                        c.case
                    ),
                ));
            }
        }
        if let Some(first) = self.scaling.first() {
            let keys: Vec<_> = first.latency_s.keys().collect();
            if let Some(i) = self
                .scaling
                .iter()
                .position(|p| p.latency_s.keys().collect::<Vec<_>>() != keys)
            {
                return Err(InputError::field(
                    origin,
                    format!("scaling[{i}].latency_s"),
                    format!("other backends than the first point ({keys:?})"),
                ));
            }
        }
        Ok(())
    }
}

/// Reads IPOPT's measured medians per case: a JSON object `{"case index": seconds}` (from
/// `benches/peers`); keys that are not case indices are left out.
pub fn read_ipopt(path: &Path) -> Result<BTreeMap<usize, f64>, InputError> {
    let m: BTreeMap<String, f64> = crate::problem::read_json(path)?;
    Ok(m.into_iter()
        .filter_map(|(k, v)| k.parse().ok().map(|k| (k, v)))
        .collect())
}
