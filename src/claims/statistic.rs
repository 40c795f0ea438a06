//! The hypotheses' statistics over matched units, and one test's interval and verdict.

use std::collections::BTreeMap;

use super::*;
use crate::actor::Controller;
use crate::stats::{cluster_bootstrap, Interval, Statistic};

pub(super) const CTL: [Controller; 3] = [Controller::Mpc, Controller::Rql, Controller::Sql];

/// Matched units of `cells`: the keys every controller of every cell has, grouped by start, each
/// unit the values `pick` reads from the controllers' metrics, cell after cell.
pub(super) fn units(
    cells: &[&Cell],
    pick: &[fn(&Metrics) -> f64],
) -> BTreeMap<usize, Vec<Vec<f64>>> {
    let mut out: BTreeMap<usize, Vec<Vec<f64>>> = BTreeMap::new();
    let Some(keys) = cells
        .first()
        .and_then(|c| c.episodes.get(&Controller::Mpc))
        .map(|m| m.keys().copied().collect::<Vec<_>>())
    else {
        return out;
    };
    'key: for key in keys {
        let mut u = Vec::new();
        for cell in cells {
            for f in pick {
                for ctl in CTL {
                    match cell.episodes.get(&ctl).and_then(|m| m.get(&key)) {
                        Some(m) => u.push(f(m)),
                        None => continue 'key,
                    }
                }
            }
        }
        out.entry(key.0).or_default().push(u);
    }
    out
}

pub(super) fn cost(m: &Metrics) -> f64 {
    m.cost
}
pub(super) fn effort(m: &Metrics) -> f64 {
    m.effort
}
pub(super) fn time(m: &Metrics) -> f64 {
    m.stabilisation_time_s
}
pub(super) fn distance(m: &Metrics) -> f64 {
    m.final_distance
}
pub(super) fn stabilised(m: &Metrics) -> f64 {
    m.stabilised
}
pub(super) fn heading(m: &Metrics) -> f64 {
    m.final_heading
}

/// Within a cell the unit is [cost, effort, time, distance, stabilised, heading] × [MPC, RQL,
/// SQL], then (appended by [`with_paired_effort`]) the pairs in which SQL and the other both
/// stabilise: [both(SQL, MPC), both·(effort(SQL) − effort(MPC)), both(SQL, RQL), both·(…)].
pub(super) const CELL_PICK: [fn(&Metrics) -> f64; 6] =
    [cost, effort, time, distance, stabilised, heading];

/// Appends to each cell unit the effort differences over the pairs that both stabilise.
pub(super) fn with_paired_effort(by_start: &mut BTreeMap<usize, Vec<Vec<f64>>>) {
    for u in by_start.values_mut().flatten() {
        let (e, st) = ([u[3], u[4], u[5]], [u[12], u[13], u[14]]);
        for x in 0..2 {
            let both = st[2] * st[x];
            u.push(both);
            u.push(both * (e[2] - e[x]));
        }
    }
}

pub(super) fn sql_least(v: &[f64], block: usize) -> f64 {
    let b = 3 * block;
    (v[b + 2] - v[b]).max(v[b + 2] - v[b + 1])
}

/// The parts of a hypothesis: each a statistic that must be below 0, with its name, and whether
/// it enters the verdict (an intersection–union test: the claim holds only when every verdict
/// part holds) or is only shown beside it.
pub(super) fn parts(h: Hypothesis) -> &'static [(&'static str, bool)] {
    match h {
        Hypothesis::SqlLeastEffort => &[
            ("effort over the pairs that both stabilise", true),
            ("unconditional effort (shown, not tested)", false),
        ],
        Hypothesis::SqlSmallestFinalError => {
            &[("final distance", true), ("final heading error", true)]
        }
        Hypothesis::RqlAdvantageLargerShort | Hypothesis::SqlAdvantageLargerShort => &[
            ("relative advantage larger at the short horizon", true),
            ("beats MPC at the short horizon", true),
        ],
        _ => &[("statistic", true)],
    }
}

/// The statistic of part `k` of a hypothesis on a unit's mean vector (cell: `CELL_PICK` layout
/// with the paired effort; pair: costs [MPC, RQL, SQL] short, then long).
pub(super) fn statistic(h: Hypothesis, k: usize, v: &[f64]) -> f64 {
    let rel = |c: usize, base: usize| (v[base + c] - v[base]) / v[base];
    // a mean over the pairs that both stabilise: NaN when there is none
    let paired = |x: usize| {
        if v[18 + 2 * x] > 0.0 {
            v[19 + 2 * x] / v[18 + 2 * x]
        } else {
            f64::NAN
        }
    };
    match (h, k) {
        (Hypothesis::RqlBelowMpc, _) => v[1] - v[0],
        (Hypothesis::SqlBelowMpc, _) => v[2] - v[0],
        (Hypothesis::SqlBelowRql, _) => v[2] - v[1],
        (Hypothesis::SqlLeastEffort, 0) => paired(0).max(paired(1)),
        (Hypothesis::SqlLeastEffort, _) => sql_least(v, 1),
        (Hypothesis::SqlFastestStabilisation, _) => sql_least(v, 2),
        (Hypothesis::SqlSmallestFinalError, 0) => sql_least(v, 3),
        (Hypothesis::SqlSmallestFinalError, _) => sql_least(v, 5),
        (Hypothesis::RqlAdvantageLargerShort, 0) => rel(1, 0) - rel(1, 3),
        (Hypothesis::RqlAdvantageLargerShort, _) => v[1] - v[0],
        (Hypothesis::SqlAdvantageLargerShort, 0) => rel(2, 0) - rel(2, 3),
        (Hypothesis::SqlAdvantageLargerShort, _) => v[2] - v[0],
        (Hypothesis::MpcBetterLong, _) => v[3] - v[0],
        (Hypothesis::RqlBetterLong, _) => v[4] - v[1],
        (Hypothesis::SqlBetterLong, _) => v[5] - v[2],
    }
}

/// Per start: (start, the statistic over its own units, their number).
pub(super) type PerStart = Vec<(usize, f64, usize)>;

pub(super) type BoxedStatistic = Box<dyn Fn(&[f64]) -> f64>;

pub(super) fn mean_vector(units: &[Vec<f64>]) -> Vec<f64> {
    let n = units.len() as f64;
    let mut m = vec![0.0; units.first().map_or(0, Vec::len)];
    for u in units {
        for (a, x) in m.iter_mut().zip(u) {
            *a += x / n;
        }
    }
    m
}

/// Every part of every hypothesis in `hs` over the same resamples: per hypothesis, its parts'
/// intervals and the main part's per-start estimates.
pub(super) fn test(
    hs: &[Hypothesis],
    by_start: &BTreeMap<usize, Vec<Vec<f64>>>,
    b: usize,
    o: &ClaimOptions,
    seed: u64,
) -> Vec<(Vec<Interval>, PerStart)> {
    let clusters: Vec<Vec<Vec<f64>>> = by_start.values().cloned().collect();
    let index: Vec<(Hypothesis, usize)> = hs
        .iter()
        .flat_map(|&h| (0..parts(h).len()).map(move |k| (h, k)))
        .collect();
    let fs: Vec<BoxedStatistic> = index
        .iter()
        .map(|&(h, k)| Box::new(move |v: &[f64]| statistic(h, k, v)) as BoxedStatistic)
        .collect();
    let refs: Vec<Statistic<'_>> = fs.iter().map(|f| f.as_ref()).collect();
    let mut ints = cluster_bootstrap(&clusters, &refs, b, seed, o.alpha).into_iter();
    hs.iter()
        .map(|&h| {
            let part_ints: Vec<Interval> = ints.by_ref().take(parts(h).len()).collect();
            let per = by_start
                .iter()
                .map(|(s, u)| (*s, statistic(h, 0, &mean_vector(u)), u.len()))
                .collect();
            (part_ints, per)
        })
        .collect()
}

/// The verdict of a test from its parts' intervals (the verdict parts of [`parts`]): not
/// testable when the main estimate is not a number; else holds when every verdict part holds,
/// fails when any fails, undecided otherwise. Its p-value (Holm's): the largest of the parts'
/// when it does not fail, the smallest of the failing parts' when it fails (NaN: not testable).
pub(super) fn combine(h: Hypothesis, ints: &[Interval]) -> (Verdict, Interval) {
    let mut main = ints[0];
    let used: Vec<&Interval> = parts(h)
        .iter()
        .zip(ints)
        .filter(|((_, v), _)| *v)
        .map(|(_, i)| i)
        .collect();
    if !main.estimate.is_finite() || used.iter().any(|i| !i.p.is_finite()) {
        main.p = f64::NAN;
        main.p_mc_error = f64::NAN;
        return (Verdict::NotTestable, main);
    }
    let verdicts: Vec<Verdict> = used.iter().map(|i| Verdict::of(i)).collect();
    let failing = || {
        used.iter()
            .zip(&verdicts)
            .filter(|(_, v)| **v == Verdict::Fails)
    };
    let (verdict, at) = if verdicts.contains(&Verdict::Fails) {
        let at = failing()
            .map(|(i, _)| **i)
            .min_by(|a, b| a.p.total_cmp(&b.p))
            .expect("a failing part");
        (Verdict::Fails, at)
    } else {
        let at = used
            .iter()
            .map(|i| **i)
            .max_by(|a, b| a.p.total_cmp(&b.p))
            .expect("a verdict part");
        let all_hold = verdicts.iter().all(|v| *v == Verdict::Holds);
        (
            if all_hold {
                Verdict::Holds
            } else {
                Verdict::Undecided
            },
            at,
        )
    };
    main.p = at.p;
    main.p_mc_error = at.p_mc_error;
    (verdict, main)
}
