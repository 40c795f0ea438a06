//! The bench as one run: oracle cases, scaling, replays, closed loops, the long horizon.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::Path;

use mpcrl_solvers::{BackendKind, BackendSettings, Nlp};

use crate::actor::{ActorProblem, Controller};
use crate::environment::{digest_path, Provenance};
use crate::error::HarnessError;
use crate::runner::{Stepper, StepperOptions, DEFAULT_STATIONARITY_TOL};

use super::measure::*;
use super::oracle::*;
use super::targets::Metric;
use super::*;
use crate::results::bench::*;

/// What to benchmark.
#[derive(Clone, Debug)]
pub struct BenchOptions<'a> {
    /// The oracle file, when present.
    pub cases: Option<&'a Path>,
    /// Timed cold solves per oracle case and backend.
    pub repeat: usize,
    /// The horizons of the growth sweep (empty: none).
    pub scaling_ns: &'a [usize],
    /// The backends, in the order of the rows (by default every registered one).
    pub backends: Vec<BackendKind>,
    /// Closed-loop episodes per SQP variant (sqp-rti's cost against sqp's), when both are among
    /// `backends`.
    pub closed_loop: bool,
    /// The fine-step oracle (`benches/peers/fine_cases.py`), when given: its cold solves and the
    /// fine-step closed loops.
    pub fine: Option<&'a Path>,
    /// The peer script's answers (`benches/peers/peers.py`) on the fine-step cases, when given
    /// (with `fine`): verified and set against the backends.
    pub peers: &'a [&'a Path],
    /// Whether a missing peer fails the bench (under CI).
    pub require_peers: bool,
}

impl Default for BenchOptions<'_> {
    fn default() -> Self {
        BenchOptions {
            cases: None,
            repeat: 5,
            scaling_ns: &[],
            backends: BackendKind::all(),
            closed_loop: true,
            fine: None,
            peers: &[],
            require_peers: false,
        }
    }
}

/// Runs the benchmark.
pub fn run(o: &BenchOptions) -> Result<Bench, HarnessError> {
    let backends = &o.backends;
    let mut targets = kernel_targets()?;
    let res = replay_latency(backends, 12, None, 10)?;
    replay_targets(backends, &res, &mut targets);
    // the backends fast enough for the passes, the cold oracle solves and the sweep
    let (fast, converging) = fast_and_converging(backends, &res);
    targets.push(critic_target());
    let mut long_horizon = long_horizon_section(o, &fast, &converging, &mut targets)?;

    let (case_rows, case_solves, cases_file, mut accuracy) =
        oracle_section(o, &converging, &mut long_horizon)?;
    accuracy.extend(res.accuracy.clone());
    let (scaling, exponents) = scaling_section(&fast, o.scaling_ns)?;
    let fine = fine_section(o)?;
    let problems = problem_digests(o, cases_file)?;
    let mut environment = crate::environment::environment(1);
    if let Some(p) = fine.as_ref().and_then(|f| f.peers.as_ref()) {
        environment.peers = p.versions.clone();
    }
    Ok(Bench {
        environment,
        provenance: Provenance {
            experiment: None,
            datasets: vec![res.dataset.digest.clone()],
            problems,
        },
        stationarity_tol: DEFAULT_STATIONARITY_TOL,
        targets,
        cases: case_rows,
        case_solves,
        accuracy,
        scaling,
        exponents,
        long_horizon,
        fine,
    })
}

/// The `backends` whose replayed median step in `res` is at most [`SLOW_STEP_S`], and those of
/// them that iterate to convergence.
fn fast_and_converging(
    backends: &[BackendKind],
    res: &crate::replay::ReplayResult,
) -> (Vec<BackendKind>, Vec<BackendKind>) {
    let fast: Vec<BackendKind> = backends
        .iter()
        .copied()
        .filter(|k| res.summary[k].latency_s.p50 <= SLOW_STEP_S)
        .collect();
    let converging: Vec<BackendKind> = fast
        .iter()
        .copied()
        .filter(|k| k.iterates_to_convergence())
        .collect();
    (fast, converging)
}

/// The row of one critic update (M = 10, 15 features).
fn critic_target() -> Target {
    // critic update, M = 10
    let mut critic = filled_critic();
    let t = time_per_call(51, 200, || {
        black_box(critic.update());
    });
    row(Metric::CriticUpdate, None, t, &[])
}

/// The long horizon at N = 12: the `converging` backends' matched tolerances (with the oracle
/// cases), the warm-step medians of the `fast` backends (into `targets`) and at the matched
/// tolerances, and the SQP variants' closed loops when both are benchmarked.
fn long_horizon_section(
    o: &BenchOptions,
    fast: &[BackendKind],
    converging: &[BackendKind],
    targets: &mut [Target],
) -> Result<LongHorizon, HarnessError> {
    let mut long_horizon = LongHorizon {
        tolerances: TOLERANCES.to_vec(),
        matched: BTreeMap::new(),
        closed_loop: BTreeMap::new(),
    };
    if let Some(path) = o.cases {
        let all = load_cases(path)?;
        for &k in converging
            .iter()
            .filter(|k| k.tolerance_setting().is_some())
        {
            long_horizon.matched.insert(k, loosest_matched(&all, k)?);
        }
    }
    warm_targets(fast, targets, &mut long_horizon)?;
    let variants = [BackendKind::SQP, BackendKind::SQP_RTI];
    if o.closed_loop && variants.iter().all(|k| o.backends.contains(k)) {
        for k in variants {
            long_horizon.closed_loop.insert(k, closed_loop(k)?);
        }
    }
    Ok(long_horizon)
}

/// The fine-step sweep (when `o.fine` is given) and, with the peers' answers, the comparison
/// against the peers.
fn fine_section(o: &BenchOptions) -> Result<Option<FineSweep>, HarnessError> {
    let mut fine = o
        .fine
        .map(|p| fine::run(p, o.repeat.min(FINE_REPEAT), o.closed_loop))
        .transpose()?;
    if let (Some(f), Some(fine_path), Some(peers_path)) = (fine.as_mut(), o.fine, o.peers.first()) {
        let tail = f
            .closed_loop
            .iter()
            .find(|l| l.backend == BackendKind::SQP && l.horizon_steps == 120)
            .map(|l| l.latency.p99 / l.latency.p50);
        let cmp = super::peers::compare(o.peers, fine_path, &f.cases, tail)?;
        check_peers(o, peers_path, &cmp)?;
        f.peers = Some(cmp);
    }
    Ok(fine)
}

/// Fails when peers are missing from `cmp` and `o` requires them (under CI).
fn check_peers(
    o: &BenchOptions,
    peers_path: &Path,
    cmp: &crate::results::peers::PeerComparison,
) -> Result<(), HarnessError> {
    let missing = cmp.missing();
    if o.require_peers && !missing.is_empty() {
        let list: Vec<String> = missing.iter().map(|(n, m)| format!("{n} ({m})")).collect();
        return Err(crate::input::InputError::field(
            &peers_path.display().to_string(),
            "peers",
            format!(
                "peers missing from this machine (required under CI): {}",
                list.join(", ")
            ),
        )
        .into());
    }
    Ok(())
}

/// The digests of the problem files: the oracle cases' (`cases_file`), the fine-step oracle's
/// and, with it, the peers' answers.
fn problem_digests(
    o: &BenchOptions,
    cases_file: Option<crate::environment::FileDigest>,
) -> Result<Vec<crate::environment::FileDigest>, HarnessError> {
    let mut problems: Vec<_> = cases_file.into_iter().collect();
    if let Some(p) = o.fine {
        problems.push(digest_path(p)?);
    }
    for p in o.peers.iter().filter(|_| o.fine.is_some()) {
        problems.push(digest_path(p)?);
    }
    Ok(problems)
}

/// The most timed cold solves per fine-step case and backend (N up to 120).
pub const FINE_REPEAT: usize = 5;

/// The kernels timed alone: cost and gradient per controller, the exact Hessian, one SQP
/// iteration, at N = 12.
fn kernel_targets() -> Result<Vec<Target>, HarnessError> {
    let mut targets = Vec::new();
    for c in Controller::ALL {
        let t = cost_gradient_time(c, 12);
        targets.push(row(Metric::CostGradient(c), None, t, &[]));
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
        targets.push(row(Metric::Hessian, None, t, &[]));
        let state = p.state();
        let mut rti = Stepper::with_problem(p, &StepperOptions::defaults(BackendKind::SQP_RTI))?;
        let t = time_per_call(31, 50, || {
            black_box(rti.solve_from(state, &u));
        });
        targets.push(row(Metric::SqpIteration, None, t, &[]));
    }
    Ok(targets)
}

/// One row per backend from the replay `res` (its first pass: the verdicts and gaps).
fn replay_targets(
    backends: &[BackendKind],
    res: &crate::replay::ReplayResult,
    targets: &mut Vec<Target>,
) {
    for &k in backends {
        let s = &res.summary[&k];
        let within = res
            .steps
            .iter()
            .filter(|st| st.backends[&k].gap <= 1e-6)
            .count() as f64
            / res.steps.len() as f64;
        let states = res.steps.len().to_string();
        let mut r = row(
            Metric::WarmStep,
            Some(k),
            s.latency_s.p50,
            &[("states", &states)],
        );
        r.within_1e6 = Some(within);
        r.solves = Some(s.solves.clone());
        targets.push(r);
    }
}

/// The warm-step medians of the `fast` backends, pooled over passes taken in turn (the
/// verdicts and gaps of the rows stay those of the first replay, all backends at each state),
/// and those of the backends at their matched tolerances.
fn warm_targets(
    fast: &[BackendKind],
    targets: &mut [Target],
    long_horizon: &mut LongHorizon,
) -> Result<(), HarnessError> {
    let mut configs: Vec<(BackendKind, Option<BackendSettings>)> =
        fast.iter().map(|&k| (k, None)).collect();
    for (&k, m) in &long_horizon.matched {
        if let Some(opts) = m.tolerance.and_then(|t| with_tolerance(k, t)) {
            configs.push((k, Some(opts.settings)));
        }
    }
    let medians = warm_medians(&configs, 12, None, WARM_PASSES)?;
    for ((kind, settings), (m, verdicts)) in configs.iter().zip(medians) {
        if settings.is_some() {
            if let Some(row) = long_horizon.matched.get_mut(kind) {
                row.warm_s = Some(m);
                row.warm_solves = Some(verdicts);
            }
            continue;
        }
        for r in targets.iter_mut().filter(|r| r.backend == Some(*kind)) {
            r.set_value(Some(m));
        }
    }
    Ok(())
}

/// The cold oracle cases (when given) solved by the `converging` backends: timing rows,
/// verdicts, the file's digest and the comparisons at equal accuracy; the backends at their
/// matched tolerances too.
#[allow(clippy::type_complexity)]
fn oracle_section(
    o: &BenchOptions,
    converging: &[BackendKind],
    long_horizon: &mut LongHorizon,
) -> Result<
    (
        Vec<CaseTiming>,
        BTreeMap<BackendKind, SolveCounts>,
        Option<crate::environment::FileDigest>,
        Vec<EqualAccuracy>,
    ),
    HarnessError,
> {
    let Some(path) = o.cases else {
        return Ok((Vec::new(), BTreeMap::new(), None, Vec::new()));
    };
    let matched: Vec<(BackendKind, StepperOptions)> = long_horizon
        .matched
        .iter()
        .filter_map(|(&k, m)| Some((k, with_tolerance(k, m.tolerance?)?)))
        .collect();
    let extra: Vec<StepperOptions> = matched.iter().map(|(_, s)| s.clone()).collect();
    let (rows, counts, acc, cold) = oracle_cases(path, o.repeat, converging, &extra)?;
    for ((k, _), m) in matched.iter().zip(cold) {
        if let Some(row) = long_horizon.matched.get_mut(k) {
            row.cold_s = Some(m.median_s);
            row.cold_solves = Some(m.solves);
        }
    }
    Ok((rows, counts, Some(digest_path(path)?), acc))
}

/// The warm-step latency against N (`scaling_ns`) and the fitted growth exponents.
fn scaling_section(
    scaled: &[BackendKind],
    scaling_ns: &[usize],
) -> Result<(Vec<ScalingPoint>, BTreeMap<String, f64>), HarnessError> {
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
        let pts: Vec<(usize, f64)> = scaling.iter().map(|s| s.n).zip(ys).collect();
        super::fine::fit_exponent(&pts)
    };
    let mut exponents = BTreeMap::new();
    if scaling.len() >= 2 {
        exponents.insert(
            "cost+gradient".to_string(),
            fit(scaling.iter().map(|s| s.cost_gradient_s).collect()),
        );
        for &k in scaled {
            exponents.insert(
                k.name().to_string(),
                fit(scaling.iter().map(|s| s.latency_s[&k]).collect()),
            );
        }
    }
    Ok((scaling, exponents))
}
