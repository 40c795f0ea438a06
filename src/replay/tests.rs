//! By-hand tests of the replay's bookkeeping: goals, critic files, segments, gaps, summaries.

use super::*;
use crate::dataset::Trajectory;

fn step(objectives: &[(BackendKind, f64, f64)]) -> ReplayStep {
    ReplayStep {
        t: 0.0,
        state: [0.0; 3],
        logged_cmd: None,
        backends: objectives
            .iter()
            .map(|&(kind, objective, time)| {
                let b = BackendStep {
                    solve: crate::runner::SolveRecord {
                        objective,
                        solve_time_s: time,
                        status: crate::runner::Status::Converged,
                        verified: true,
                        iterations: 1,
                    },
                    action: [0.0; 2],
                    gap: f64::NAN,
                };
                (kind, b)
            })
            .collect(),
    }
}

#[test]
fn goals_parse_as_final_or_three_numbers() {
    assert_eq!(parse_goal("final"), Ok(Goal::Final));
    assert_eq!(parse_goal(" 1 , -2,0.5"), Ok(Goal::Pose([1.0, -2.0, 0.5])));
    assert_eq!(parse_goal("1,x,3"), Err("`x` is not a number".into()));
    let err = parse_goal("1,2").unwrap_err();
    assert!(err.contains("goal") && err.contains('3'), "{err}");
    assert!(parse_goal("1,2,inf").is_err());
}

#[test]
fn critic_files_need_features_and_as_many_weights_in_range() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let theta: Vec<String> = (0..15).map(|i| format!("{i}.5")).collect();
    let ok = write(
        "ok.json",
        &format!(
            r#"{{"features": "quadratic", "theta": [{}]}}"#,
            theta.join(",")
        ),
    );
    let c = load_critic(&ok).unwrap();
    assert_eq!(c.features, Features::Quadratic);
    assert_eq!(c.theta[0], 0.5);
    assert_eq!(c.theta[14], 14.5);
    let cases = [
        (r#"{"theta": [1]}"#, "field `features`: missing"),
        (
            r#"{"features": "cubic", "theta": [1]}"#,
            "unknown critic features `cubic`",
        ),
        (r#"{"features": "quadratic"}"#, "field `theta`: missing"),
        (
            r#"{"features": "quadratic", "theta": [1, 2]}"#,
            "expected 15 numbers, got 2",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let err = load_critic(&write(&format!("bad{i}.json"), text)).unwrap_err();
        assert!(err.to_string().contains(want), "{i}: {err}");
    }
    let mut big = theta.clone();
    big[3] = "2e12".into();
    let p = write(
        "big.json",
        &format!(
            r#"{{"features": "quadratic", "theta": [{}]}}"#,
            big.join(",")
        ),
    );
    let err = load_critic(&p).unwrap_err().to_string();
    assert!(err.contains("field `theta[3]`: 2e12 is above"), "{err}");
    big[3] = "1e12".into();
    let p = write(
        "edge.json",
        &format!(
            r#"{{"features": "quadratic", "theta": [{}]}}"#,
            big.join(",")
        ),
    );
    assert_eq!(load_critic(&p).unwrap().theta[3], 1e12);
}

#[test]
fn segments_flatten_into_one_list_with_their_starts_and_finite_commands() {
    let seg = |t0: f64, n: usize, cmd: Option<Vec<[f64; 2]>>| Trajectory {
        t: (0..n).map(|k| t0 + k as f64).collect(),
        x: (0..n).map(|k| k as f64).collect(),
        y: vec![t0; n],
        yaw: vec![0.5; n],
        cmd,
        ..Trajectory::default()
    };
    let prep = crate::dataset::Prepared {
        format: Format::Csv,
        raw: Trajectory::default(),
        findings: Vec::new(),
        cleaning: Cleaning::default(),
        segments: vec![
            seg(0.0, 2, Some(vec![[0.1, 0.2], [f64::NAN, 0.2]])),
            seg(10.0, 3, None),
            seg(20.0, 1, Some(vec![[0.3, f64::INFINITY]])),
        ],
    };
    let (poses, times, cmds, starts) = flatten(&prep);
    assert_eq!(starts, [0, 2, 5]);
    assert_eq!(times, [0.0, 1.0, 10.0, 11.0, 12.0, 20.0]);
    assert_eq!(poses[3], [1.0, 10.0, 0.5]);
    assert_eq!(poses[5], [0.0, 20.0, 0.5]);
    assert_eq!(cmds, [Some([0.1, 0.2]), None, None, None, None, None]);
}

#[test]
fn gaps_and_summaries_by_hand() {
    let (s, l) = (BackendKind::SQP, BackendKind::LBFGS);
    let mut steps = vec![
        step(&[(s, 2.0, 0.001), (l, 4.0, 0.003)]),
        step(&[(s, 0.0, 0.002), (l, 1e-9, 0.001)]),
        step(&[(s, f64::NAN, 0.004), (l, -3.0, 0.002)]),
    ];
    set_gaps(&mut steps);
    let gaps =
        |k: BackendKind| -> Vec<f64> { steps.iter().map(|st| st.backends[&k].gap).collect() };
    assert_eq!(gaps(s), [0.0, 0.0, f64::INFINITY]);
    assert_eq!(gaps(l), [1.0, 1e-9, 0.0]);
    let handling: BTreeMap<_, _> = [(s, "box".to_string()), (l, "reparam".to_string())].into();
    let counted = SolveCounts {
        solves: 3,
        verified: 2,
        ..SolveCounts::default()
    };
    let counts: BTreeMap<_, _> = [(l, counted.clone())].into();
    let sum = summarise(&steps, handling, counts);
    let (a, b) = (&sum[&s], &sum[&l]);
    assert_eq!(
        (a.bounds_handling.as_str(), b.bounds_handling.as_str()),
        ("box", "reparam")
    );
    assert_eq!(a.solves, SolveCounts::default());
    assert_eq!(b.solves, counted);
    assert_eq!((a.best_count, b.best_count), (2, 2));
    assert_eq!(a.gap_mean, f64::INFINITY);
    assert!((b.gap_mean - (1.0 + 1e-9) / 3.0).abs() < 1e-15);
    assert_eq!((a.gap_median, b.gap_median), (0.0, 1e-9));
    assert_eq!((a.gap_max, b.gap_max), (f64::INFINITY, 1.0));
    assert_eq!(a.objective_mean, 1.0);
    assert!((b.objective_mean - (1.0 + 1e-9) / 3.0).abs() < 1e-15);
    assert_eq!(a.latency_s, Latency::of(&[0.001, 0.002, 0.004]));
    assert_eq!(b.latency_s.max, 0.003);
    assert_eq!(b.latency_s.n, 3);
    // no finite objective: a mean of 0, not NaN
    let mut lone = vec![step(&[(s, f64::NAN, 0.001)])];
    set_gaps(&mut lone);
    let sum = summarise(&lone, [(s, String::new())].into(), BTreeMap::new());
    assert_eq!(sum[&s].objective_mean, 0.0);
    assert_eq!(sum[&s].best_count, 0);
}

fn embedded(cold_every: usize, max_steps: usize, goal: Goal) -> ReplayConfig {
    ReplayConfig {
        controller: Controller::Mpc,
        backends: vec![BackendKind::SQP, BackendKind::LBFGS],
        horizon_steps: 6,
        dt: 0.1,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        profile: Profile::Paper,
        goal,
        critic: None,
        prepare: PrepareOptions::default(),
        max_steps: Some(max_steps),
        settings: Vec::new(),
        tol: crate::runner::DEFAULT_STATIONARITY_TOL,
        faults: None,
        cold_every,
    }
}

/// A short replay of the embedded data: its first states in the goal frame, every backend at
/// each, and cold solves of every second state compared at equal accuracy only when asked for.
#[test]
fn a_replay_solves_each_state_and_compares_its_cold_share() {
    let path = Path::new(crate::dataset::EMBEDDED_NAME);
    let prep = prepare(path, &PrepareOptions::default(), 0.1).unwrap();
    let (poses, times, _, _) = flatten(&prep);
    let res = run(path, &embedded(2, 5, Goal::Final)).unwrap();
    assert_eq!(res.steps.len(), 5);
    assert_eq!(res.dataset.states, 5);
    assert_eq!(res.dataset.samples, prep.raw.len());
    assert_eq!(res.dataset.goal, poses[4]);
    for (k, s) in res.steps.iter().enumerate() {
        assert_eq!(s.t, times[k]);
        assert_eq!(s.state, to_goal_frame(poses[k], poses[4]));
        assert_eq!(s.backends.len(), 2);
    }
    assert_eq!(res.steps[4].state.map(f64::abs), [0.0; 3]);
    let acc = res.accuracy.expect("cold solves asked for");
    assert_eq!(acc.problems, 3);
    assert_eq!(acc.id, "replay_mpc_n6");
    assert!(acc.source.contains("every 2-th state"), "{}", acc.source);
    assert_eq!(res.summary.len(), 2);
    assert!(res.summary.values().all(|s| s.solves.solves == 5));
    // no cold solves without `cold_every`; a given goal sets the frame
    let g = [0.5, -0.25, 1.0];
    let res = run(path, &embedded(0, 3, Goal::Pose(g))).unwrap();
    assert!(res.accuracy.is_none());
    assert_eq!(res.dataset.goal, g);
    assert_eq!(res.steps[2].state, to_goal_frame(poses[2], g));
    let e = run(path, &embedded(0, 0, Goal::Final))
        .unwrap_err()
        .to_string();
    assert!(e.ends_with("no states to replay"), "{e}");
}

/// Settings given for one backend reach that backend only.
#[test]
fn settings_given_for_one_backend_reach_it_alone() {
    let path = Path::new(crate::dataset::EMBEDDED_NAME);
    let mut cfg = embedded(0, 4, Goal::Final);
    let one = BackendSettings::default_for(BackendKind::LBFGS)
        .with("max_iter", serde_json::json!(1))
        .unwrap();
    cfg.settings = vec![one];
    let res = run(path, &cfg).unwrap();
    let its = |k: BackendKind| -> Vec<u64> {
        res.steps
            .iter()
            .map(|s| s.backends[&k].solve.iterations)
            .collect()
    };
    assert!(
        its(BackendKind::LBFGS).iter().all(|&i| i <= 1),
        "{:?}",
        its(BackendKind::LBFGS)
    );
    assert!(
        its(BackendKind::SQP).iter().any(|&i| i > 1),
        "{:?}",
        its(BackendKind::SQP)
    );
    for k in [BackendKind::SQP, BackendKind::LBFGS] {
        assert_eq!(
            res.summary[&k].bounds_handling,
            BackendSettings::default_for(k).bounds_handling()
        );
    }
}
