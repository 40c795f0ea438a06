//! The sweep's measurements: cold solves of the fine-step cases, the closed loops at δ = h and
//! the growth exponents.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{BackendKind, Nlp};

use crate::actor::Controller;
use crate::error::HarnessError;
use crate::runner::{gap, SolveCounts, Stepper, StepperOptions};
use crate::stats::{median, Latency};

use super::super::oracle::{Case, Cases};
use super::super::CLOSED_LOOP_STARTS;
use super::{FINE_BACKENDS, FINE_LOOP_BACKENDS, FINE_LOOP_DURATION_S};
use crate::bench::targets::MAX_TAIL;
use crate::results::bench::{FineCase, FineLoop, FineSweep, SlowSplit};

/// Least-squares slope of ln y against ln n.
pub fn fit_exponent(points: &[(usize, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(_, y)| *y > 0.0 && y.is_finite())
        .map(|&(n, y)| ((n as f64).ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return f64::NAN;
    }
    let m = pts.len() as f64;
    let sx = pts.iter().map(|p| p.0).sum::<f64>() / m;
    let sy = pts.iter().map(|p| p.1).sum::<f64>() / m;
    let num: f64 = pts.iter().map(|p| (p.0 - sx) * (p.1 - sy)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - sx).powi(2)).sum();
    num / den
}

/// Runs the sweep: `repeat` timed cold solves per case and backend (round-robin), then the
/// closed loops when `closed_loop`.
pub fn run(path: &Path, repeat: usize, closed_loop: bool) -> Result<FineSweep, HarnessError> {
    let text = crate::input::read_text(path)?;
    let all: Cases = crate::input::parse_json(&path.display().to_string(), &text)?;
    let mut cases = Vec::new();
    for (i, c) in all.cases.into_iter().enumerate() {
        cases.push(cold_case(path, i, c, repeat)?);
    }
    let ns = horizons(&cases);
    let mut loops = Vec::new();
    if closed_loop {
        for &n in &ns {
            for k in FINE_LOOP_BACKENDS {
                loops.push(fine_loop(k, n)?);
            }
        }
    }
    let cold_exponents = cold_exponents(&cases, &ns);
    let warm_exponents = warm_exponents(&loops);
    Ok(FineSweep {
        about: all.about.unwrap_or_default(),
        cases,
        closed_loop: loops,
        cold_exponents,
        warm_exponents,
        peers: None,
    })
}

/// The horizons N of `cases`, ascending, each once.
pub(super) fn horizons(cases: &[FineCase]) -> Vec<usize> {
    let mut v: Vec<usize> = cases.iter().map(|c| c.horizon_steps).collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// Case `i` of the file at `path`: `repeat` timed cold solves from zero per backend
/// (round-robin), the medians and the last solve's gap, verdict and iterations.
fn cold_case(path: &Path, i: usize, c: Case, repeat: usize) -> Result<FineCase, HarnessError> {
    let file =
        crate::problem::ProblemFile::validate(&format!("{} case {i}", path.display()), c.problem)?;
    let state = file.problem().state();
    let x0 = vec![0.0; file.problem().dim()];
    let mut steppers = FINE_BACKENDS
        .iter()
        .map(|&k| Stepper::with_problem(file.problem(), &StepperOptions::defaults(k)))
        .collect::<Result<Vec<_>, _>>()?;
    let (times, last) = super::super::oracle::round_robin(&mut steppers, state, &x0, repeat);
    let mut row = FineCase {
        case: i,
        controller: file.spec.controller,
        horizon_steps: file.spec.horizon_steps,
        ipopt_s: c.ipopt_wall_median_s,
        median_s: BTreeMap::new(),
        rel_error: BTreeMap::new(),
        verified: BTreeMap::new(),
        iterations: BTreeMap::new(),
    };
    for ((&k, t), j) in FINE_BACKENDS.iter().zip(&times).zip(&last) {
        row.median_s.insert(k, median(t));
        row.rel_error
            .insert(k, gap(j.objective(), c.best_objective));
        row.verified.insert(k, j.verified());
        row.iterations.insert(k, j.iterations());
    }
    Ok(row)
}

/// The cold growth exponent per backend and IPOPT's, fitted to the median over each N's cases.
fn cold_exponents(cases: &[FineCase], ns: &[usize]) -> BTreeMap<String, f64> {
    let cold_median = |n: usize, f: &dyn Fn(&FineCase) -> Option<f64>| {
        let t: Vec<f64> = cases
            .iter()
            .filter(|c| c.horizon_steps == n)
            .filter_map(f)
            .collect();
        (n, median(&t))
    };
    let mut cold_exponents = BTreeMap::new();
    for k in FINE_BACKENDS {
        let pts: Vec<_> = ns
            .iter()
            .map(|&n| cold_median(n, &|c| c.median_s.get(&k).copied()))
            .collect();
        cold_exponents.insert(k.name().to_string(), fit_exponent(&pts));
    }
    let pts: Vec<_> = ns
        .iter()
        .map(|&n| cold_median(n, &|c| Some(c.ipopt_s)))
        .collect();
    cold_exponents.insert("ipopt".into(), fit_exponent(&pts));
    cold_exponents
}

/// The warm growth exponent of the closed loops' p50 per backend with at least two horizons.
fn warm_exponents(loops: &[FineLoop]) -> BTreeMap<String, f64> {
    let mut warm_exponents = BTreeMap::new();
    for k in FINE_LOOP_BACKENDS {
        let pts: Vec<_> = loops
            .iter()
            .filter(|l| l.backend == k)
            .map(|l| (l.horizon_steps, l.latency.p50))
            .collect();
        if pts.len() >= 2 {
            warm_exponents.insert(k.name().to_string(), fit_exponent(&pts));
        }
    }
    warm_exponents
}

/// MPC episodes of `kind` from the closed-loop starts, N actions over 1.2 s, δ = h.
fn fine_loop(kind: BackendKind, n: usize) -> Result<FineLoop, HarnessError> {
    let h = 1.2 / n as f64;
    let mut costs = Vec::new();
    let mut times = Vec::new();
    let mut iterations = 0u64;
    let mut solves = SolveCounts::default();
    let mut records = Vec::new();
    for start in CLOSED_LOOP_STARTS {
        let raw = crate::episode::RawEpisode {
            controller: Some(Controller::Mpc),
            backend: Some(kind),
            horizon_steps: Some(n as f64),
            pred_step: Some(h),
            dt: Some(h),
            start: Some(start.to_vec()),
            duration: Some(FINE_LOOP_DURATION_S),
            ..Default::default()
        };
        let cfg = raw.validate("bench fine-step closed loop")?;
        let r = crate::episode::run(&cfg)?;
        costs.push(r.accumulated_cost);
        times.extend(r.records.iter().map(|s| s.solve.solve_time_s));
        iterations += r.records.iter().map(|s| s.solve.iterations).sum::<u64>();
        solves.merge(&r.solves);
        records.push(r.records);
    }
    let latency = Latency::of(&times);
    let iterations_mean = iterations as f64 / times.len().max(1) as f64;
    let mut slow = SlowSplit::default();
    for (i, st) in records.iter().flat_map(|r| r.iter().enumerate()) {
        if st.solve.solve_time_s <= MAX_TAIL * latency.p50 {
            continue;
        }
        slow.total += 1;
        if i == 0 {
            slow.first += 1;
        } else if st.fallback {
            slow.fallback += 1;
        } else if st.solve.iterations as f64 > 2.0 * iterations_mean {
            slow.iterations += 1;
        } else {
            slow.other += 1;
        }
    }
    Ok(FineLoop {
        horizon_steps: n,
        backend: kind,
        dt_s: h,
        deadline_misses: times.iter().filter(|&&t| t > h).count() as u64,
        iterations_mean,
        latency,
        costs,
        solves,
        slow,
    })
}
