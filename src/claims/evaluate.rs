//! Every hypothesis over the cells and horizon pairs: bootstrap sizes from the family, resampling
//! near thresholds, Holm's correction, the rows with critic quality and the tolerance curve.

use super::*;
use crate::actor::Controller;
use crate::stats::{cluster_bootstrap, holm, Interval};

/// The smallest bootstrap size for a family of `m` tests at level `alpha`: the smallest
/// attainable p-value, 2/(B + 1), at most α/(10·m), so that Holm's first threshold α/m is ten
/// times the resolution.
pub fn bootstrap_for_family(m: usize, alpha: f64) -> usize {
    (20.0 * m.max(1) as f64 / alpha).ceil() as usize
}

/// The most resamples [`evaluate`] goes to while some p-value is within three Monte-Carlo errors
/// of a threshold that decides its verdict.
pub const MAX_BOOTSTRAP: usize = 320_000;

/// Tests every hypothesis on `cells` (each already eligible: not degenerate, reliable) and on
/// the horizon `pairs` (indices into `cells`: short, long); `long_s` is the longest horizon,
/// where the final-error claim is tested.
///
/// The bootstrap size is at least `o.bootstrap` and at least [`bootstrap_for_family`] of the
/// largest family. While a p-value lies within three Monte-Carlo errors of the threshold that
/// decides it (α for the raw verdict, its Holm step's α/(m − i)), the cell or pair it belongs to
/// is resampled again with four times as many resamples, up to [`MAX_BOOTSTRAP`], so that a
/// verdict does not depend on the bootstrap's seed; a p-value still that near at the most
/// resamples is marked ([`ClaimRow::near_threshold`]).
pub fn evaluate(
    cells: &[Cell],
    pairs: &[(usize, usize)],
    long_s: f64,
    o: &ClaimOptions,
    family_definition: &str,
) -> Claims {
    let m = cells.len().max(pairs.len());
    let b0 = o.bootstrap.max(bootstrap_for_family(m, o.alpha));
    let mut b = vec![b0; cells.len() + pairs.len()];
    let mut tested: Vec<Vec<ClaimRow>> = (0..b.len())
        .map(|k| test_unit(cells, pairs, long_s, o, k, b[k]))
        .collect();
    loop {
        let c = correct(&tested, o, family_definition, cells);
        let grow: Vec<usize> = (0..b.len())
            .filter(|&k| b[k] < MAX_BOOTSTRAP && c.near(&tested[k]))
            .collect();
        if grow.is_empty() {
            let mut c = c;
            let near: Vec<bool> = c.rows.iter().map(|r| c.near_threshold_row(r)).collect();
            for (r, n) in c.rows.iter_mut().zip(near) {
                r.near_threshold = n;
            }
            return c;
        }
        for k in grow {
            b[k] = (4 * b[k]).min(MAX_BOOTSTRAP);
            tested[k] = test_unit(cells, pairs, long_s, o, k, b[k]);
        }
    }
}

/// The rows of test unit `k`: cell k, or pair k − cells.len(), with `b` resamples.
pub(super) fn test_unit(
    cells: &[Cell],
    pairs: &[(usize, usize)],
    long_s: f64,
    o: &ClaimOptions,
    k: usize,
    b: usize,
) -> Vec<ClaimRow> {
    let mut rows = Vec::new();
    if let Some(cell) = cells.get(k) {
        let mut by_start = units(&[cell], &CELL_PICK);
        with_paired_effort(&mut by_start);
        let mut hs: Vec<Hypothesis> = Hypothesis::ALL
            .into_iter()
            .filter(|h| h.scope() == Scope::Cell)
            .collect();
        if (cell.horizon_s - long_s).abs() < 1e-9 {
            hs.push(Hypothesis::SqlSmallestFinalError);
        }
        let seed = o.seed.wrapping_add(1_000 * k as u64);
        let shares = {
            let clusters: Vec<Vec<Vec<f64>>> = by_start.values().cloned().collect();
            let f = |i: usize| move |v: &[f64]| v[12 + i];
            let (a, c, d) = (f(0), f(1), f(2));
            let r = cluster_bootstrap(&clusters, &[&a, &c, &d], b, seed + 1, o.alpha);
            [r[0], r[1], r[2]]
        };
        let corr = critic_quality(&[cell]);
        for (h, (ints, per_start)) in hs.iter().zip(test(&hs, &by_start, b, o, seed)) {
            let (mut verdict, mut interval) = combine(*h, &ints);
            // a stabilisation test with no stabilised episode at all compares censored lengths
            if *h == Hypothesis::SqlFastestStabilisation && shares.iter().all(|s| s.estimate == 0.0)
            {
                verdict = Verdict::NotTestable;
                interval.p = f64::NAN;
                interval.p_mc_error = f64::NAN;
            }
            let r = row(
                *h,
                cell.label.clone(),
                vec![cell.horizon_s],
                verdict,
                interval,
                ints,
                per_start,
                corr,
            );
            rows.push(r.with_shares(
                (*h == Hypothesis::SqlFastestStabilisation).then_some(shares),
                b,
            ));
        }
        return rows;
    }
    let pk = k - cells.len();
    let (s, l) = pairs[pk];
    let by_start = units(&[&cells[s], &cells[l]], &[cost]);
    let hs: Vec<Hypothesis> = Hypothesis::ALL
        .into_iter()
        .filter(|h| h.scope() == Scope::Pair)
        .collect();
    let seed = o.seed.wrapping_add(1_000_000 + 1_000 * pk as u64);
    let corr = critic_quality(&[&cells[s], &cells[l]]);
    for (h, (ints, per_start)) in hs.iter().zip(test(&hs, &by_start, b, o, seed)) {
        let (verdict, interval) = combine(*h, &ints);
        // a run's pair is one cell at two horizons; a study's, two settings
        let cell = if cells[s].label == cells[l].label {
            cells[s].label.clone()
        } else {
            format!("{} vs {}", cells[s].label, cells[l].label)
        };
        let horizons = vec![cells[s].horizon_s, cells[l].horizon_s];
        let r = row(*h, cell, horizons, verdict, interval, ints, per_start, corr);
        rows.push(r.with_shares(None, b));
    }
    rows
}

/// Holm's correction within each family over the tested rows, and the families' counts.
pub(super) fn correct(
    tested: &[Vec<ClaimRow>],
    o: &ClaimOptions,
    family_definition: &str,
    cells: &[Cell],
) -> Claims {
    let mut rows: Vec<ClaimRow> = tested.iter().flatten().cloned().collect();
    let mut families = Vec::new();
    for h in Hypothesis::ALL {
        let idx: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].hypothesis == h)
            .collect();
        let p: Vec<f64> = idx.iter().map(|&i| rows[i].interval.p).collect();
        for (&i, rejected) in idx.iter().zip(holm(&p, o.alpha)) {
            rows[i].corrected = match rows[i].verdict {
                Verdict::NotTestable => Verdict::NotTestable,
                v if rejected => v,
                _ => Verdict::Undecided,
            };
        }
        let count = |f: &dyn Fn(&ClaimRow) -> Verdict| {
            let mut c = [0; 3];
            for &i in &idx {
                match f(&rows[i]) {
                    Verdict::Holds => c[0] += 1,
                    Verdict::Fails => c[1] += 1,
                    Verdict::Undecided => c[2] += 1,
                    Verdict::NotTestable => {}
                }
            }
            c
        };
        let not_testable = idx
            .iter()
            .filter(|&&i| rows[i].verdict == Verdict::NotTestable)
            .count();
        let (claim, stat) = h.statement();
        families.push(Family {
            hypothesis: h,
            claim: claim.into(),
            statistic: stat.into(),
            tests: idx.len() - not_testable,
            raw: count(&|r| r.verdict),
            corrected: count(&|r| r.corrected),
            not_testable,
        });
    }
    Claims {
        options: *o,
        bootstrap_used: rows.iter().map(|r| r.bootstrap).max().unwrap_or(0),
        family_definition: family_definition.into(),
        starts: rows.iter().map(|r| r.interval.clusters).max().unwrap_or(0),
        families,
        rows,
        excluded: Vec::new(),
        tolerance_curve: cells.iter().flat_map(tolerance_curve).collect(),
        agreement: Vec::new(),
    }
}

/// The critic's quality in RQL's and SQL's episodes of `cells`, per controller (RQL, SQL): the
/// mean correlation of Q̂ with the return, the median held-out TD trend and the share of
/// episodes stabilised (NaN where none).
pub(super) fn critic_quality(cells: &[&Cell]) -> [[f64; 3]; 2] {
    let mut out = [[f64::NAN; 3]; 2];
    for (o, ctl) in out.iter_mut().zip([Controller::Rql, Controller::Sql]) {
        let eps: Vec<&crate::claims::Metrics> = cells
            .iter()
            .filter_map(|c| c.episodes.get(&ctl))
            .flat_map(|m| m.values())
            .collect();
        let v: Vec<f64> = eps
            .iter()
            .map(|e| e.critic_corr)
            .filter(|x| x.is_finite())
            .collect();
        if !v.is_empty() {
            o[0] = v.iter().sum::<f64>() / v.len() as f64;
        }
        let t: Vec<f64> = eps
            .iter()
            .map(|e| e.critic_trend)
            .filter(|x| x.is_finite())
            .collect();
        if !t.is_empty() {
            o[1] = crate::stats::median(&t);
        }
        if !eps.is_empty() {
            o[2] = eps.iter().map(|e| e.stabilised).sum::<f64>() / eps.len() as f64;
        }
    }
    out
}

/// The correlation of Q̂ with the Monte-Carlo return below which an RL verdict is marked
/// "critic not learning".
pub const CRITIC_CORR_MIN: f64 = 0.5;

#[allow(clippy::too_many_arguments)]
pub(super) fn row(
    h: Hypothesis,
    cell: String,
    horizons_s: Vec<f64>,
    verdict: Verdict,
    interval: Interval,
    ints: Vec<Interval>,
    per_start: PerStart,
    corr: [[f64; 3]; 2],
) -> ClaimRow {
    let names = parts(h);
    let parts = if names.len() > 1 {
        names
            .iter()
            .zip(&ints)
            .map(|((name, in_verdict), i)| Part {
                name: (*name).into(),
                in_verdict: *in_verdict,
                interval: *i,
                verdict: Verdict::of(i),
            })
            .collect()
    } else {
        Vec::new()
    };
    // the worse of the claim's critics: the smaller correlation and share, the larger trend
    let worst = |i: usize, min: bool| {
        match h.critics() {
            [] => None,
            cs => Some(cs.iter().map(|&c| corr[c][i]).fold(
                if min {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                },
                |a, b| if min { a.min(b) } else { a.max(b) },
            )),
        }
        .filter(|c| c.is_finite())
    };
    let critic_q_return_corr = worst(0, true);
    ClaimRow {
        hypothesis: h,
        cell,
        horizons_s,
        verdict,
        corrected: Verdict::Undecided,
        interval,
        per_start,
        stabilised_share: None,
        parts,
        critic_q_return_corr,
        critic_learning: critic_q_return_corr.map(|c| c >= CRITIC_CORR_MIN),
        critic_td_trend: worst(1, false),
        critic_stabilised: worst(2, true),
        bootstrap: 0,
        near_threshold: false,
    }
}

/// The tolerances [m] of the stabilised-share curve: 0.02, 0.04, …, 0.20.
pub const CURVE_TOLERANCES_M: [f64; 10] =
    [0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20];

/// The stabilised share of each controller of a cell at each of [`CURVE_TOLERANCES_M`].
pub(super) fn tolerance_curve(cell: &Cell) -> Vec<CurveRow> {
    CTL.iter()
        .filter_map(|ctl| {
            let d: Vec<f64> = cell
                .episodes
                .get(ctl)?
                .values()
                .map(|m| m.hold_distance)
                .filter(|d| !d.is_nan())
                .collect();
            (!d.is_empty()).then(|| CurveRow {
                cell: cell.label.clone(),
                horizon_s: cell.horizon_s,
                controller: *ctl,
                episodes: d.len(),
                shares: CURVE_TOLERANCES_M
                    .iter()
                    .map(|t| d.iter().filter(|x| **x <= *t).count() as f64 / d.len() as f64)
                    .collect(),
            })
        })
        .collect()
}

/// Why a setting cannot test the claims, or None: with N = 1 the actor's only stage is the
/// current state, so MPC's action reaches no costed state (ρ's action weights only penalise
/// it) and RQL's and SQL's critics start at Q̂ = ρ, as inert; with no state weight in ρ no
/// action reaches a costed state at any N.
pub fn degenerate_reason(horizon_steps: usize, weights: &[f64]) -> Option<String> {
    if horizon_steps < 2 {
        return Some(format!(
            "N = {horizon_steps}: the only stage is the current state, which no action changes, so MPC's objective does not depend on where the action leads (and Q̂ starts at ρ)"
        ));
    }
    if weights.iter().take(3).all(|w| *w == 0.0) {
        return Some("R has no state weight: no action reaches a costed state".into());
    }
    None
}
