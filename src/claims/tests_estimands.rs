//! The estimands on hand-made episode tables: the intersection–union test of "a larger advantage
//! at the short horizon", effort at equal outcome, "not testable", and verdicts that do not move
//! with the bootstrap's seed.

use super::*;

/// An episode's metrics: cost, effort, stabilisation (None: never), final distance.
fn ep(cost: f64, effort: f64, stab: Option<f64>) -> Metrics {
    Metrics {
        cost,
        effort,
        stabilisation_time_s: censored_time(stab, 20.0),
        stabilised: if stab.is_some() { 1.0 } else { 0.0 },
        final_distance: if stab.is_some() { 0.02 } else { 0.5 },
        final_heading: 0.05,
        hold_distance: if stab.is_some() { 0.02 } else { 0.5 },
        critic_corr: f64::NAN,
        critic_trend: f64::NAN,
    }
}

/// A cell of `starts` × 3 seeds; `f(controller index, start, seed)` gives each episode.
fn cell(label: &str, h: f64, starts: usize, f: &dyn Fn(usize, usize, u64) -> Metrics) -> Cell {
    let mut c = Cell {
        label: label.into(),
        horizon_s: h,
        horizon_steps: (h * 10.0).round() as usize,
        ..Cell::default()
    };
    for s in 0..starts {
        for seed in 0..3u64 {
            for (k, ctl) in CTL.iter().enumerate() {
                c.episodes
                    .entry(*ctl)
                    .or_default()
                    .insert((s, seed), f(k, s, seed));
            }
        }
    }
    c
}

fn wiggle(s: usize, seed: u64) -> f64 {
    ((s as f64) * 0.731 + (seed as f64) * 0.377).sin()
}

fn row(c: &Claims, h: Hypothesis) -> &ClaimRow {
    c.rows.iter().find(|r| r.hypothesis == h).unwrap()
}

/// RQL's relative gap to MPC is −0 % at 0.2 s and +50 % at 1.2 s: the difference of relative
/// gaps is −0.5 and its interval lies below 0, which alone made the old statistic hold. RQL does
/// not beat MPC at the short horizon (it costs 5 more there), so the intersection–union test
/// fails and its note names the part; with RQL 20 below MPC at the short horizon it holds.
#[test]
fn the_larger_short_advantage_fails_when_there_is_no_short_advantage() {
    let pair = |short_gap: f64| {
        let short = cell("H0.2", 0.2, 8, &|k, s, seed| {
            let base = 100.0 + wiggle(s, seed);
            ep(if k == 1 { base + short_gap } else { base }, 1.0, None)
        });
        let long = cell("H1.2", 1.2, 8, &|k, s, seed| {
            let base = 100.0 + wiggle(s, seed);
            ep(if k == 1 { 1.5 * base } else { base }, 1.0, None)
        });
        evaluate(
            &[short, long],
            &[(0, 1)],
            1.2,
            &ClaimOptions::default(),
            "test",
        )
    };
    let c = pair(5.0);
    let r = row(&c, Hypothesis::RqlAdvantageLargerShort);
    assert!(r.interval.estimate < -0.4, "{r:?}");
    assert_eq!(r.parts.len(), 2);
    assert_eq!(
        r.parts[0].verdict,
        Verdict::Holds,
        "the relative part alone holds"
    );
    assert_eq!(
        r.parts[1].verdict,
        Verdict::Fails,
        "no advantage at the short horizon"
    );
    assert!((r.parts[1].interval.estimate - 5.0).abs() < 1e-9);
    assert_eq!(r.verdict, Verdict::Fails);
    let md = markdown(&c, None, &|l| l.to_string());
    assert!(
        md.contains("beats MPC at the short horizon: 5.000 ["),
        "{md}"
    );
    // no difference at the short horizon: the relative part holds, the other is undecided
    let c = pair(0.0);
    let r = row(&c, Hypothesis::RqlAdvantageLargerShort);
    assert_eq!(
        (r.parts[0].verdict, r.parts[1].verdict, r.verdict),
        (Verdict::Holds, Verdict::Undecided, Verdict::Undecided)
    );
    // an advantage at the short horizon: both parts hold, and the test's p is the larger
    let c = pair(-20.0);
    let r = row(&c, Hypothesis::RqlAdvantageLargerShort);
    assert_eq!(r.verdict, Verdict::Holds);
    let p = r.parts[0].interval.p.max(r.parts[1].interval.p);
    assert_eq!(r.interval.p, p);
}

/// SQL never stabilises and moves little (effort 0.2 against 1.0): the unconditional effort
/// difference is −0.8, but there is no pair in which SQL and another controller both stabilise,
/// so the effort claim is not testable, in no family; once SQL stabilises in some episodes the
/// claim is tested over exactly those pairs.
#[test]
fn the_effort_claim_gives_no_verdict_for_a_controller_that_never_reaches_the_goal() {
    let stalls = cell("c", 1.2, 6, &|k, s, seed| {
        let e = if k == 2 {
            0.2
        } else {
            1.0 + 0.01 * wiggle(s, seed)
        };
        ep(100.0, e, (k != 2).then_some(5.0))
    });
    let c = evaluate(&[stalls], &[], 1.2, &ClaimOptions::default(), "test");
    let r = row(&c, Hypothesis::SqlLeastEffort);
    assert_eq!(
        (r.verdict, r.corrected),
        (Verdict::NotTestable, Verdict::NotTestable)
    );
    assert!(r.interval.estimate.is_nan() && r.interval.p.is_nan());
    assert!(!r.parts[1].in_verdict);
    assert!(
        r.parts[1].interval.estimate < -0.7,
        "the unconditional figure is shown: {r:?}"
    );
    let fam = c
        .families
        .iter()
        .find(|f| f.hypothesis == Hypothesis::SqlLeastEffort)
        .unwrap();
    assert_eq!((fam.tests, fam.not_testable, fam.raw), (0, 1, [0, 0, 0]));
    // its NaN estimates (per start too) are written as null and read back
    let back: Claims = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
    let b = back
        .rows
        .iter()
        .find(|r| r.hypothesis == Hypothesis::SqlLeastEffort)
        .unwrap();
    assert_eq!(b.verdict, Verdict::NotTestable);
    assert!(b.per_start.iter().all(|p| p.1.is_nan()) && b.interval.estimate.is_nan());
    // SQL stabilises from starts 0–2 only, there with effort 0.9 against 1.0 ± 0.01: the
    // paired statistic is −0.1 ± the wiggle over those pairs, not −0.8
    let some = cell("c", 1.2, 6, &|k, s, seed| {
        let reaches = k != 2 || s < 3;
        let e = match (k, reaches) {
            (2, true) => 0.9,
            (2, false) => 0.2,
            _ => 1.0 + 0.01 * wiggle(s, seed),
        };
        ep(100.0, e, reaches.then_some(5.0))
    });
    let c = evaluate(&[some], &[], 1.2, &ClaimOptions::default(), "test");
    let r = row(&c, Hypothesis::SqlLeastEffort);
    let mean_other: f64 = (0..3)
        .flat_map(|s| (0..3).map(move |seed| 1.0 + 0.01 * wiggle(s, seed)))
        .sum::<f64>()
        / 9.0;
    assert!(
        (r.interval.estimate - (0.9 - mean_other)).abs() < 1e-12,
        "{r:?}"
    );
    assert_eq!(r.verdict, Verdict::Holds);
}

/// No controller stabilises in any episode: the stabilisation-time claim compares censored
/// lengths only, so it is not testable and leaves its family; the cost claims are tested.
#[test]
fn a_stabilisation_test_with_nothing_stabilised_is_not_testable() {
    let none = cell("c", 0.2, 6, &|k, s, seed| {
        ep(100.0 - 10.0 * k as f64 + wiggle(s, seed), 1.0, None)
    });
    let c = evaluate(&[none], &[], 1.2, &ClaimOptions::default(), "test");
    let r = row(&c, Hypothesis::SqlFastestStabilisation);
    assert_eq!(
        (r.verdict, r.corrected),
        (Verdict::NotTestable, Verdict::NotTestable)
    );
    assert!(r.interval.p.is_nan());
    assert_eq!(r.interval.estimate, 0.0);
    let fam = c
        .families
        .iter()
        .find(|f| f.hypothesis == Hypothesis::SqlFastestStabilisation)
        .unwrap();
    assert_eq!((fam.tests, fam.not_testable), (0, 1));
    assert_eq!(row(&c, Hypothesis::RqlBelowMpc).verdict, Verdict::Holds);
    let md = markdown(&c, None, &|l| l.to_string());
    assert!(md.contains("| not testable | not testable |"), "{md}");
    // the tolerance curve: nobody within any tolerance (hold distance 0.5 m)
    assert!(c
        .tolerance_curve
        .iter()
        .all(|r| r.shares.iter().all(|s| *s == 0.0)));
    assert_eq!(c.tolerance_curve.len(), 3);
}

/// A family of effects from clear to faint, two of them with p-values within a Monte-Carlo error
/// or two of α at the first 10 000 resamples (0.054 and 0.046 at 320 000: at 10 000 their raw
/// verdicts differ between these five seeds): the raw and the corrected verdicts are the same
/// for the five seeds, as the cells near a threshold are resampled again with more.
#[test]
fn verdicts_do_not_move_with_the_bootstrap_seed() {
    let cells: Vec<Cell> = [-3.0, -1.2, -0.31, -0.32, -0.6, 0.0, 0.5]
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            cell(&format!("c{i}"), 1.2, 10, &move |k, s, seed| {
                let noise = 2.0 * wiggle(s + 51, seed + 3);
                let own = ((s * 7 + seed as usize * 3 + k) as f64).sin();
                ep(
                    100.0 + noise + if k == 1 { d + own } else { 0.0 },
                    1.0,
                    Some(5.0),
                )
            })
        })
        .collect();
    let verdicts = |seed: u64| {
        let o = ClaimOptions {
            seed,
            ..ClaimOptions::default()
        };
        let c = evaluate(&cells, &[], 1.2, &o, "test");
        let grown = c.rows.iter().filter(|r| r.bootstrap > 10_000).count();
        let v = c
            .rows
            .iter()
            .map(|r| (r.hypothesis, r.cell.clone(), r.verdict, r.corrected))
            .collect::<Vec<_>>();
        (v, grown)
    };
    let (first, grown) = verdicts(1);
    assert!(grown > 0, "no cell was resampled again");
    let rql: Vec<_> = first
        .iter()
        .filter(|v| v.0 == Hypothesis::RqlBelowMpc)
        .map(|v| v.2)
        .collect();
    assert_eq!(rql[2..4], [Verdict::Undecided, Verdict::Holds], "{rql:?}");
    for seed in 2..=5 {
        assert_eq!(verdicts(seed).0, first, "seed {seed}");
    }
}
