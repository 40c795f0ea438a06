//! The claims against hand-computed values.

use super::*;
use crate::actor::Controller;

fn m(cost: f64, stab: Option<f64>) -> Metrics {
    Metrics {
        cost,
        effort: cost / 10.0,
        stabilisation_time_s: censored_time(stab, 20.0),
        stabilised: if stab.is_some() { 1.0 } else { 0.0 },
        final_distance: cost / 100.0,
        final_heading: 0.0,
        hold_distance: if stab.is_some() { 0.01 } else { 1.0 },
        critic_corr: f64::NAN,
        critic_trend: f64::NAN,
    }
}

#[test]
fn never_stabilised_episodes_are_censored_at_the_length_not_dropped() {
    // SQL stabilises at 5 s, 7 s and never; MPC at 10 s, never, never (20 s episodes)
    let sql = [Some(5.0), Some(7.0), None];
    let mpc = [Some(10.0), None, None];
    let t =
        |v: &[Option<f64>]| v.iter().map(|s| censored_time(*s, 20.0)).sum::<f64>() / v.len() as f64;
    // restricted means (5 + 7 + 20)/3 and (10 + 20 + 20)/3
    assert!((t(&sql) - 32.0 / 3.0).abs() < 1e-12);
    assert!((t(&mpc) - 50.0 / 3.0).abs() < 1e-12);
    // dropping the censored ones would compare 6 with 10; censoring keeps MPC's two misses
    let mut cell = Cell {
        label: "c".into(),
        horizon_s: 1.2,
        horizon_steps: 12,
        ..Cell::default()
    };
    for (k, (s, p)) in sql.iter().zip(&mpc).enumerate() {
        let key = (k, 0);
        cell.episodes
            .entry(Controller::Mpc)
            .or_default()
            .insert(key, m(100.0, *p));
        cell.episodes
            .entry(Controller::Rql)
            .or_default()
            .insert(key, m(90.0, *p));
        cell.episodes
            .entry(Controller::Sql)
            .or_default()
            .insert(key, m(80.0, *s));
    }
    let c = evaluate(&[cell], &[], 1.2, &ClaimOptions::default(), "test");
    let row = c
        .rows
        .iter()
        .find(|r| r.hypothesis == Hypothesis::SqlFastestStabilisation)
        .unwrap();
    // max over X of time(SQL) − time(X): both X have mean 50/3, so 32/3 − 50/3 = −6
    assert!((row.interval.estimate + 6.0).abs() < 1e-12, "{row:?}");
    let share = row.stabilised_share.unwrap();
    assert!((share[0].estimate - 1.0 / 3.0).abs() < 1e-12);
    assert!((share[2].estimate - 2.0 / 3.0).abs() < 1e-12);
    // the final-error claim is tested at the long horizon; cost claims: −10, −20, −10
    let est = |h: Hypothesis| {
        c.rows
            .iter()
            .find(|r| r.hypothesis == h)
            .unwrap()
            .interval
            .estimate
    };
    assert!((est(Hypothesis::RqlBelowMpc) + 10.0).abs() < 1e-12);
    assert!((est(Hypothesis::SqlBelowMpc) + 20.0).abs() < 1e-12);
    assert!((est(Hypothesis::SqlBelowRql) + 10.0).abs() < 1e-12);
    assert!((est(Hypothesis::SqlSmallestFinalError) + 0.1).abs() < 1e-12);
}

#[test]
fn pairs_compare_relative_advantages_and_holm_corrects_within_a_family() {
    // short cell: MPC 100, RQL 50 (rel −0.5); long cell: MPC 100, RQL 90 (rel −0.1)
    let cell = |h: f64, rql: f64, n: usize| {
        let mut c = Cell {
            label: format!("H{h}"),
            horizon_s: h,
            horizon_steps: (h * 10.0) as usize,
            ..Cell::default()
        };
        for s in 0..n {
            for seed in 0..2u64 {
                let wiggle = (s as f64) + seed as f64 * 0.5;
                c.episodes
                    .entry(Controller::Mpc)
                    .or_default()
                    .insert((s, seed), m(100.0 + wiggle, None));
                c.episodes
                    .entry(Controller::Rql)
                    .or_default()
                    .insert((s, seed), m(rql + wiggle, None));
                c.episodes
                    .entry(Controller::Sql)
                    .or_default()
                    .insert((s, seed), m(rql + wiggle, None));
            }
        }
        c
    };
    let cells = [cell(0.2, 50.0, 12), cell(1.2, 90.0, 12)];
    let c = evaluate(&cells, &[(0, 1)], 1.2, &ClaimOptions::default(), "test");
    let row = |h: Hypothesis| c.rows.iter().find(|r| r.hypothesis == h).unwrap();
    let adv = row(Hypothesis::RqlAdvantageLargerShort);
    // rel at short = (mean RQL − mean MPC)/mean MPC with means 55.75 and 105.75
    let (ms, rs) = (100.0 + 5.75, 50.0 + 5.75);
    let (ml, rl) = (100.0 + 5.75, 90.0 + 5.75);
    let want = (rs - ms) / ms - (rl - ml) / ml;
    assert!((adv.interval.estimate - want).abs() < 1e-12, "{adv:?}");
    assert_eq!(adv.verdict, Verdict::Holds);
    assert_eq!(adv.interval.clusters, 12);
    assert_eq!(adv.interval.units, 24);
    // RQL costs 40 more at the long horizon: "better at the longer horizon" fails for RQL
    assert_eq!(row(Hypothesis::RqlBetterLong).verdict, Verdict::Fails);
    // MPC is the same at both: undecided, raw and corrected
    assert_eq!(row(Hypothesis::MpcBetterLong).interval.estimate, 0.0);
    assert_eq!(row(Hypothesis::MpcBetterLong).corrected, Verdict::Undecided);
    // every family counts its tests; the cost claims hold in both cells, after correction too
    let fam = c
        .families
        .iter()
        .find(|f| f.hypothesis == Hypothesis::RqlBelowMpc)
        .unwrap();
    assert_eq!(
        (fam.tests, fam.raw, fam.corrected),
        (2, [2, 0, 0], [2, 0, 0])
    );
    assert_eq!(c.starts, 12);
    // per start: start s has RQL − MPC = −50 at the short horizon
    let per = &row(Hypothesis::RqlBelowMpc).per_start;
    assert_eq!(per.len(), 12);
    assert!(per.iter().all(|p| (p.1 + 50.0).abs() < 1e-12 && p.2 == 2));
}

#[test]
fn the_resamples_follow_the_family_so_that_holm_can_reject() {
    // three cells where RQL is 10 below MPC on every episode: every resample agrees, so
    // p = 2/(B + 1). Asked for 100 resamples (p ≥ 2/101 > α/3: Holm could reject none), the
    // claims take 20·m/α = 1200 for the family of m = 3, and Holm keeps all three
    let cells: Vec<Cell> = (0..3)
        .map(|k| {
            let mut c = Cell {
                label: format!("c{k}"),
                horizon_s: 1.2,
                horizon_steps: 12,
                ..Cell::default()
            };
            for s in 0..4 {
                let w = s as f64;
                c.episodes
                    .entry(Controller::Mpc)
                    .or_default()
                    .insert((s, 0), m(100.0 + w, None));
                c.episodes
                    .entry(Controller::Rql)
                    .or_default()
                    .insert((s, 0), m(90.0 + w, None));
                c.episodes
                    .entry(Controller::Sql)
                    .or_default()
                    .insert((s, 0), m(95.0 + w, None));
            }
            c
        })
        .collect();
    let o = ClaimOptions {
        bootstrap: 100,
        seed: 1,
        alpha: 0.05,
    };
    assert_eq!(bootstrap_for_family(3, 0.05), 1200);
    assert_eq!(bootstrap_for_family(148, 0.05), 59_200);
    let c = evaluate(&cells, &[], 1.2, &o, "test");
    assert_eq!(c.bootstrap_used, 1200);
    let fam = c
        .families
        .iter()
        .find(|f| f.hypothesis == Hypothesis::RqlBelowMpc)
        .unwrap();
    assert_eq!((fam.raw, fam.corrected), ([3, 0, 0], [3, 0, 0]));
    for r in c
        .rows
        .iter()
        .filter(|r| r.hypothesis == Hypothesis::RqlBelowMpc)
    {
        assert_eq!(r.interval.p, 2.0 / 1201.0);
        let e = (r.interval.p * (1.0 - r.interval.p) / 1200.0).sqrt();
        assert!((r.interval.p_mc_error - e).abs() < 1e-15, "{r:?}");
    }
    assert!(!markdown(&c, None, &|l| l.to_string()).contains("cannot pass"));
}

#[test]
fn a_comparison_pairs_the_same_test_and_counts_changed_verdicts() {
    // RQL 10 below MPC in every episode (holds), then 10 above (fails): the verdict changes
    let cell_with = |rql: f64| {
        let mut cell = Cell {
            label: "c".into(),
            horizon_s: 0.2,
            horizon_steps: 2,
            ..Cell::default()
        };
        for start in 0..6 {
            for seed in 0..3u64 {
                let key = (start, seed);
                let noise = (start as f64 * 0.37 + seed as f64 * 0.11).sin();
                for (c, cost) in [
                    (Controller::Mpc, 100.0 + noise),
                    (Controller::Rql, 100.0 + rql + noise),
                    (Controller::Sql, 100.0 + noise),
                ] {
                    cell.episodes
                        .entry(c)
                        .or_default()
                        .insert(key, m(cost, Some(5.0)));
                }
            }
        }
        cell
    };
    let o = ClaimOptions::default();
    let a = evaluate(&[cell_with(-10.0)], &[], 1.2, &o, "test");
    let b = evaluate(&[cell_with(10.0)], &[], 1.2, &o, "test");
    let c = compare::compare(
        "base",
        "base/report.json",
        vec!["plant".into()],
        Some(&a),
        Some(&b),
    );
    assert_eq!(c.compared, a.rows.len());
    let rql = c
        .rows
        .iter()
        .find(|r| r.hypothesis == Hypothesis::RqlBelowMpc)
        .unwrap();
    assert_eq!(rql.baseline.as_ref().unwrap().corrected, Verdict::Holds);
    assert_eq!(rql.this.as_ref().unwrap().corrected, Verdict::Fails);
    assert!(rql.changed);
    // SQL equals MPC in both: no change
    let sql = c
        .rows
        .iter()
        .find(|r| r.hypothesis == Hypothesis::SqlBelowMpc)
        .unwrap();
    assert!(!sql.changed);
    assert_eq!(
        c.changed,
        c.rows.iter().filter(|r| r.changed).count(),
        "the count is the rows'"
    );
    let md = compare::markdown(&c, &|l| l.to_string());
    assert!(md.contains("which differs in: plant"), "{md}");
    assert!(
        md.contains("| `rql-below-mpc` | 1 | 1 / 0 / 0 | 0 / 1 / 0 | 1 |"),
        "{md}"
    );
    // a run without claims pairs nothing of its own
    let none = compare::compare("base", "x", vec![], Some(&a), None);
    assert_eq!((none.compared, none.changed), (0, 0));
    assert!(none.rows.iter().all(|r| r.this.is_none()));
}
