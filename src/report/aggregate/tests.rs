//! By-hand tests of the critic statistics of a group: the TD residual per second of episode
//! time, the mean final weights and the diagnostics' means.

use super::*;
use crate::episode::{EpisodeResult, RawEpisode};

/// One real RQL episode's result (0.5 s, N = 3), whose records and critic the tests rewrite.
fn rql_result() -> EpisodeResult {
    let raw: RawEpisode = toml::from_str(
        "controller = \"rql\"\nbackend = \"sqp\"\nhorizon_steps = 3\nstart = [-1.0, 0.5, 0.0]\nduration = 0.5\n",
    )
    .unwrap();
    crate::episode::run(&raw.validate("test").unwrap()).unwrap()
}

fn file(result: EpisodeResult) -> EpisodeFile {
    EpisodeFile {
        id: "e".into(),
        start: 0,
        run: 0,
        horizon_s: 0.3,
        mode: CriticMode::Online,
        episode: 0,
        result,
        experiment_sha256: None,
        sha256: None,
    }
}

/// The records' times and TD residuals replaced by `(t, td)`.
fn with_td(mut r: EpisodeResult, td: &[(f64, Option<f64>)]) -> EpisodeResult {
    let proto = r.records[0].clone();
    r.records = td
        .iter()
        .map(|&(t, td_rms)| crate::episode::StepRecord {
            t,
            td_rms,
            ..proto.clone()
        })
        .collect();
    r
}

#[test]
fn td_residuals_are_averaged_per_second_and_late_ones_land_in_the_last() {
    let mut c = ExperimentConfig::parse("paper", crate::config::PAPER_TOML).unwrap();
    c.duration = 2.5; // three one-second bins
    let base = rql_result();
    assert!(base.critic.is_some(), "an RQL episode has a critic");
    let a = file(with_td(
        base.clone(),
        &[
            (0.2, Some(1.0)),
            (0.9, Some(3.0)),
            (1.0, Some(5.0)),
            (1.5, None),
        ],
    ));
    // a record past the duration lands in the last bin
    let b = file(with_td(
        base.clone(),
        &[(2.9, Some(7.0)), (10.0, Some(9.0))],
    ));
    let s = critic_stats(&c, &[&a, &b]);
    assert_eq!(s.td_rms_over_time, [[0.0, 2.0], [1.0, 5.0], [2.0, 8.0]]);
    // an empty second is left out
    let d = file(with_td(base.clone(), &[(0.5, Some(4.0)), (2.0, Some(6.0))]));
    let s = critic_stats(&c, &[&d]);
    assert_eq!(s.td_rms_over_time, [[0.0, 4.0], [2.0, 6.0]]);
}

#[test]
fn final_weights_updates_and_diagnostics_are_over_the_group() {
    let c = ExperimentConfig::parse("paper", crate::config::PAPER_TOML).unwrap();
    let base = rql_result();
    let critic = base.critic.clone().unwrap();
    let nf = critic.theta.len();
    let mut r1 = base.clone();
    let mut r2 = base.clone();
    {
        let c1 = r1.critic.as_mut().unwrap();
        c1.theta = (0..nf).map(|i| i as f64).collect();
        (c1.updates, c1.rejected) = (3, 1);
        c1.weight_change_total = Some(2.0);
        c1.heldout_td_rms = Some(f64::NAN);
        c1.action_eig_min = Some(-0.5);
        let c2 = r2.critic.as_mut().unwrap();
        c2.theta = (0..nf).map(|i| 3.0 * i as f64 + 1.0).collect();
        (c2.updates, c2.rejected) = (5, 2);
        c2.weight_change_total = Some(4.0);
        c2.heldout_td_rms = Some(1.5);
        c2.action_eig_min = Some(-0.25);
    }
    let (e1, e2) = (file(r1), file(r2));
    let s = critic_stats(&c, &[&e1, &e2]);
    let want: Vec<f64> = (0..nf)
        .map(|i| (i as f64 + 3.0 * i as f64 + 1.0) / 2.0)
        .collect();
    assert_eq!(s.final_theta_mean.len(), nf);
    for i in 0..nf {
        assert!((s.final_theta_mean[i] - want[i]).abs() < 1e-12, "theta {i}");
    }
    assert_eq!((s.updates, s.rejected), (8, 3));
    let d = s.diagnostics.expect("both have diagnostics");
    assert_eq!(d.episodes, 2);
    assert_eq!(d.weight_change_total_mean, 3.0);
    // a non-finite value is left out of its mean
    assert_eq!(d.heldout_td_rms_mean, 1.5);
    assert_eq!(d.action_eig_min, -0.5);
    assert_eq!(d.indefinite_episodes, 2);
    // an eigenvalue of exactly 0 is not indefinite
    let mut r4 = base.clone();
    r4.critic.as_mut().unwrap().weight_change_total = Some(1.0);
    r4.critic.as_mut().unwrap().action_eig_min = Some(0.0);
    let e4 = file(r4);
    let d = critic_stats(&c, &[&e4]).diagnostics.unwrap();
    assert_eq!((d.action_eig_min, d.indefinite_episodes), (0.0, 0));
    // without a weight change total no episode has diagnostics
    let mut r3 = base.clone();
    r3.critic.as_mut().unwrap().weight_change_total = None;
    let e3 = file(r3);
    assert!(critic_stats(&c, &[&e3]).diagnostics.is_none());
}

fn as_controller(mut r: EpisodeResult, ctl: Controller, cost: f64) -> EpisodeResult {
    r.config.controller = ctl;
    r.accumulated_cost = cost;
    r
}

/// A group's deadline misses (a solve of exactly the period is none), its iterations, and the
/// paper's finding drawn from the groups' mean costs.
#[test]
fn groups_count_deadlines_and_iterations_and_findings_compare_their_costs() {
    let mut c = ExperimentConfig::parse("paper", crate::config::PAPER_TOML).unwrap();
    c.horizons_s = vec![0.3];
    c.backends = vec![BackendKind::SQP];
    let base = rql_result();
    let dt = base.config.dt;
    let timed = |times: &[(f64, u64)]| {
        let mut r = base.clone();
        let proto = r.records[0].clone();
        r.records = times
            .iter()
            .map(|&(solve_time_s, iterations)| crate::episode::StepRecord {
                solve: crate::runner::SolveRecord {
                    solve_time_s,
                    iterations,
                    ..proto.solve
                },
                ..proto.clone()
            })
            .collect();
        r
    };
    let a = file(timed(&[(dt, 1), (2.0 * dt, 2)]));
    let b = file(timed(&[(0.5 * dt, 6)]));
    let g = group_of(&c, &[&a, &b], None);
    assert_eq!(g.episodes, 2);
    assert_eq!(g.deadline_s, dt);
    assert_eq!(g.deadline_misses, 1);
    assert_eq!((g.iterations_mean, g.iterations_max), (3.0, 6));
    assert_eq!(g.latency_s.n, 3);
    // MPC 10 and 12 (mean 11), RQL 8, SQL 9
    let mut mpc = file(as_controller(base.clone(), Controller::Mpc, 10.0));
    mpc.mode = CriticMode::None;
    let mut mpc2 = mpc.clone();
    mpc2.result.accumulated_cost = 12.0;
    let rql = file(as_controller(base.clone(), Controller::Rql, 8.0));
    let sql = file(as_controller(base.clone(), Controller::Sql, 9.0));
    let groups = vec![
        group_of(&c, &[&mpc, &mpc2], None),
        group_of(&c, &[&rql], None),
        group_of(&c, &[&sql], None),
    ];
    let rows = findings(&c, &groups);
    assert_eq!(rows.len(), 1, "online only: no pretrained groups");
    let r = &rows[0];
    assert_eq!(
        (r.horizon_s, r.backend, r.critic),
        (0.3, BackendKind::SQP, CriticMode::Online)
    );
    assert_eq!((r.mpc, r.rql, r.sql), (11.0, 8.0, 9.0));
    assert!(r.rql_le_mpc && !r.sql_le_rql);
    // equal costs count as not worse
    let mut mpc8 = mpc.clone();
    mpc8.result.accumulated_cost = 8.0;
    let sql8 = file(as_controller(base.clone(), Controller::Sql, 8.0));
    let tied = vec![
        group_of(&c, &[&mpc8], None),
        groups[1].clone(),
        group_of(&c, &[&sql8], None),
    ];
    let r = &findings(&c, &tied)[0];
    assert!(r.rql_le_mpc && r.sql_le_rql);
    // without an MPC group there is no finding
    assert!(findings(&c, &groups[1..]).is_empty());
}

#[test]
fn the_timing_note_names_the_jobs_and_the_shift() {
    let note = timing_note(3);
    assert!(
        note.contains("This run had 3 parallel episode(s)"),
        "{note}"
    );
    assert!(
        note.contains(&format!("a shift of {SGM_SHIFT_S} s")),
        "{note}"
    );
    assert!(note.starts_with("Latency is the wall time of each actor solve alone"));
}

/// Groups come in the configured order of the backends, one group per backend.
#[test]
fn groups_follow_the_configured_backend_order() {
    let mut c = ExperimentConfig::parse("paper", crate::config::PAPER_TOML).unwrap();
    let order = [
        BackendKind::LBFGS,
        BackendKind::SQP,
        BackendKind::NELDER_MEAD,
    ];
    c.backends = order.to_vec();
    c.horizons_s = vec![0.3];
    let base = rql_result();
    let episodes = [
        BackendKind::SQP,
        BackendKind::NELDER_MEAD,
        BackendKind::LBFGS,
    ]
    .into_iter()
    .map(|b| {
        let mut r = base.clone();
        r.config.backend = b;
        file(r)
    })
    .collect();
    let data = RunData {
        config: c,
        episodes,
        probes: BTreeMap::new(),
        replays: Vec::new(),
        accuracy: Vec::new(),
        provenance: Default::default(),
        counts: Default::default(),
        live: None,
    };
    let report = build(&data, 1).unwrap();
    let got: Vec<BackendKind> = report.groups.iter().map(|g| g.backend).collect();
    assert_eq!(got, order);
    assert!(report.groups.iter().all(|g| g.episodes == 1));
}
