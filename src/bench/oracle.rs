//! The oracle cases solved cold by every backend: timing rows, verdicts, comparisons at equal
//! accuracy.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{BackendKind, Nlp};
use serde::Deserialize;

use crate::accuracy::{self, ColdSolve, EqualAccuracy};
use crate::error::HarnessError;
use crate::input::parse_json;
use crate::problem::{ProblemFile, RawProblem};
use crate::runner::{gap, SolveCounts, Stepper, StepperOptions};
use crate::stats::median;

use crate::results::bench::*;

#[derive(Deserialize)]
pub(super) struct Case {
    pub(super) problem: RawProblem,
    pub(super) best_objective: f64,
    pub(super) ipopt_wall_median_s: f64,
}

#[derive(Deserialize)]
pub(super) struct Cases {
    #[serde(default)]
    pub(super) about: Option<String>,
    pub(super) cases: Vec<Case>,
}

pub(super) fn load_cases(path: &Path) -> Result<Vec<(ProblemFile, f64)>, HarnessError> {
    let text = crate::input::read_text(path)?;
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
pub(super) struct MatchedCold {
    pub(super) median_s: f64,
    pub(super) solves: SolveCounts,
}

/// Cold solves of the oracle cases: timing rows, verdicts, and the comparison at equal accuracy
/// per N with the oracle's optimum as the best known; the `matched` configurations (backends at
/// their matched tolerances) too on the N = 12 cases, one result each. Each case's `repeat` timed solves go round-robin over the backends
/// (one solve of each in turn), so that a burst of load on a shared machine falls on all of
/// them alike.
#[allow(clippy::type_complexity)]
pub(super) fn oracle_cases(
    path: &Path,
    repeat: usize,
    kinds: &[BackendKind],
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
    let text = crate::input::read_text(path)?;
    let all: Cases = parse_json(&path.display().to_string(), &text)?;
    let mut rows = Vec::new();
    let mut counts: BTreeMap<BackendKind, SolveCounts> = BTreeMap::new();
    let mut sets: BTreeMap<usize, (Vec<BTreeMap<BackendKind, ColdSolve>>, Vec<f64>)> =
        BTreeMap::new();
    let mut matched_medians: Vec<Vec<f64>> = vec![Vec::new(); matched.len()];
    let mut matched_counts: Vec<SolveCounts> = vec![SolveCounts::default(); matched.len()];
    for (i, c) in all.cases.into_iter().enumerate() {
        let file = ProblemFile::validate(&format!("{} case {i}", path.display()), c.problem)?;
        let twelve = file.spec.horizon_steps == 12;
        let extra = if twelve { matched } else { &[] };
        let solved = solve_case(&file, repeat, kinds, extra)?;
        let (mut med, mut err, mut ver) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
        let mut cold = BTreeMap::new();
        for (idx, (&k, traced)) in kinds.iter().zip(solved.cold).enumerate() {
            let j = &solved.last[idx];
            counts.entry(k).or_default().add(j);
            med.insert(k, median(&solved.times[idx]));
            err.insert(k, gap(j.objective(), c.best_objective));
            ver.insert(k, j.verified());
            cold.insert(k, traced);
        }
        for (m, (meds, cnt)) in matched_medians
            .iter_mut()
            .zip(&mut matched_counts)
            .enumerate()
            .filter(|_| twelve)
        {
            cnt.add(&solved.last[kinds.len() + m]);
            meds.push(median(&solved.times[kinds.len() + m]));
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

/// One case's solves: per configuration the timed solves' times and the last judged solve, and
/// for each backend at its defaults a traced cold solve.
struct CaseSolves {
    times: Vec<Vec<f64>>,
    last: Vec<crate::runner::Judged>,
    cold: Vec<ColdSolve>,
}

/// Solves one case cold `repeat` times round-robin over the `kinds` at their defaults and the
/// `extra` configurations, then traces one cold solve of each of the `kinds`.
fn solve_case(
    file: &ProblemFile,
    repeat: usize,
    kinds: &[BackendKind],
    extra: &[StepperOptions],
) -> Result<CaseSolves, HarnessError> {
    let state = file.problem().state();
    let mut steppers = Vec::new();
    for &k in kinds {
        steppers.push(Stepper::with_problem(
            file.problem(),
            &StepperOptions::defaults(k),
        )?);
    }
    for opts in extra {
        steppers.push(Stepper::with_problem(file.problem(), opts)?);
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
    let cold = steppers
        .iter_mut()
        .take(kinds.len())
        .map(|st| {
            let (judged, trace) = st.traced_cold(state);
            ColdSolve { judged, trace }
        })
        .collect();
    Ok(CaseSolves { times, last, cold })
}
