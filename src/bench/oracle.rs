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
    let mut tally = Tally::new(matched.len());
    for (i, c) in all.cases.into_iter().enumerate() {
        let file = ProblemFile::validate(&format!("{} case {i}", path.display()), c.problem)?;
        let twelve = file.spec.horizon_steps == 12;
        let extra = if twelve { matched } else { &[] };
        let solved = solve_case(&file, repeat, kinds, extra)?;
        let case = Solved {
            index: i,
            file: &file,
            best_objective: c.best_objective,
            ipopt_s: c.ipopt_wall_median_s,
            twelve,
        };
        tally.add(&case, kinds, solved);
    }
    let Tally {
        rows,
        counts,
        sets,
        matched_medians,
        matched_counts,
    } = tally;
    let matched = matched_cold(&matched_medians, matched_counts);
    Ok((rows, counts, equal_accuracy(sets), matched))
}

/// Per N: each case's traced cold solve per backend, and the oracle's optima.
type AccuracySets = BTreeMap<usize, (Vec<BTreeMap<BackendKind, ColdSolve>>, Vec<f64>)>;

/// The cold solves of the oracle cases gathered case by case.
struct Tally {
    /// One timing row per case.
    rows: Vec<CaseTiming>,
    /// The verdicts per backend at its defaults.
    counts: BTreeMap<BackendKind, SolveCounts>,
    /// Per N: each case's traced cold solve per backend, and the oracle's optima.
    sets: AccuracySets,
    /// Per matched configuration: the per-case medians over the N = 12 cases.
    matched_medians: Vec<Vec<f64>>,
    /// Per matched configuration: the verdicts over the N = 12 cases.
    matched_counts: Vec<SolveCounts>,
}

/// One oracle case and what the tally needs of it beside its solves.
struct Solved<'a> {
    /// Its index in the file.
    index: usize,
    /// The validated problem.
    file: &'a ProblemFile,
    /// The oracle's optimum.
    best_objective: f64,
    /// IPOPT's median wall time from the file [s].
    ipopt_s: f64,
    /// Whether N = 12 (the matched configurations were solved too).
    twelve: bool,
}

impl Tally {
    /// An empty tally for `matched` matched configurations.
    fn new(matched: usize) -> Self {
        Tally {
            rows: Vec::new(),
            counts: BTreeMap::new(),
            sets: BTreeMap::new(),
            matched_medians: vec![Vec::new(); matched],
            matched_counts: vec![SolveCounts::default(); matched],
        }
    }

    /// Adds `case` solved by the `kinds` (then the matched configurations when N = 12).
    fn add(&mut self, case: &Solved, kinds: &[BackendKind], solved: CaseSolves) {
        let (mut med, mut err, mut ver) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
        let mut cold = BTreeMap::new();
        for (idx, (&k, traced)) in kinds.iter().zip(solved.cold).enumerate() {
            let j = &solved.last[idx];
            self.counts.entry(k).or_default().add(j);
            med.insert(k, median(&solved.times[idx]));
            err.insert(k, gap(j.objective(), case.best_objective));
            ver.insert(k, j.verified());
            cold.insert(k, traced);
        }
        for (m, (meds, cnt)) in self
            .matched_medians
            .iter_mut()
            .zip(&mut self.matched_counts)
            .enumerate()
            .filter(|_| case.twelve)
        {
            cnt.add(&solved.last[kinds.len() + m]);
            meds.push(median(&solved.times[kinds.len() + m]));
        }
        let spec = &case.file.spec;
        let set = self.sets.entry(spec.horizon_steps).or_default();
        set.0.push(cold);
        set.1.push(case.best_objective);
        self.rows.push(CaseTiming {
            case: case.index,
            controller: spec.controller,
            horizon_steps: spec.horizon_steps,
            ipopt_file_median_s: case.ipopt_s,
            median_s: med,
            rel_error: err,
            verified: ver,
        });
    }
}

/// Per matched configuration: the median over the N = 12 cases of its per-case `medians` (NaN:
/// none) and its verdicts `counts`.
fn matched_cold(medians: &[Vec<f64>], counts: Vec<SolveCounts>) -> Vec<MatchedCold> {
    medians
        .iter()
        .zip(counts)
        .map(|(meds, solves)| MatchedCold {
            median_s: if meds.is_empty() {
                f64::NAN
            } else {
                median(meds)
            },
            solves,
        })
        .collect()
}

/// The comparison at equal accuracy per N, the oracle's optimum the best known.
fn equal_accuracy(sets: AccuracySets) -> Vec<EqualAccuracy> {
    sets.into_iter()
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
        .collect()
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
    let (times, last) = round_robin(&mut steppers, state, &x0, repeat);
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

/// `repeat` (at least one) timed solves from `x0` at `state` per stepper, taking turns so that
/// a burst of load cannot fall on one configuration alone: per stepper the solves' times, and
/// every stepper's last judged solve.
pub(super) fn round_robin(
    steppers: &mut [Stepper],
    state: crate::model::Pose,
    x0: &[f64],
    repeat: usize,
) -> (Vec<Vec<f64>>, Vec<crate::runner::Judged>) {
    let mut times = vec![Vec::with_capacity(repeat); steppers.len()];
    let mut last = Vec::new();
    for _ in 0..repeat.max(1) {
        last.clear();
        for (st, t) in steppers.iter_mut().zip(times.iter_mut()) {
            let j = st.solve_from(state, x0);
            t.push(j.time_s);
            last.push(j);
        }
    }
    (times, last)
}
