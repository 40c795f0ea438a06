//! Replays of real recordings, and a critic fitted on real logs.

mod common;

use std::path::PathBuf;

use mpcrl::actor::Controller;
use mpcrl::critic::{fit_offline, transitions};
use mpcrl::dataset::{prepare, PrepareOptions};
use mpcrl::episode::{run, RawEpisode};
use mpcrl::model::Profile;
use mpcrl::replay::{self, Goal, ReplayConfig};
use mpcrl::solvers::BackendKind;

fn config(controller: Controller, profile: Profile) -> ReplayConfig {
    ReplayConfig {
        controller,
        backends: vec![BackendKind::Sqp, BackendKind::Lbfgs],
        horizon_steps: 12,
        dt: 0.1,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        profile,
        goal: Goal::Final,
        critic: None,
        prepare: PrepareOptions::default(),
        max_steps: Some(150),
        settings: Vec::new(),
        tol: mpcrl::runner::DEFAULT_STATIONARITY_TOL,
        cold_every: 0,
        faults: None,
    }
}

fn check(path: &std::path::Path, profile: Profile, expect_cmd: bool) {
    for controller in Controller::ALL {
        let res = replay::run(path, &config(controller, profile)).unwrap();
        assert_eq!(res.steps.len(), 150);
        let lim = profile.limits();
        for s in &res.steps {
            assert_eq!(s.backends.len(), 2);
            assert_eq!(
                s.logged_cmd.is_some(),
                expect_cmd,
                "logged command beside the action"
            );
            for b in s.backends.values() {
                assert!(b.objective.is_finite());
                assert!(b.action[0].abs() <= lim.v_max && b.action[1].abs() <= lim.omega_max);
            }
        }
        for (name, sum) in &res.summary {
            // verified by the harness itself, not only claimed by the backend
            assert!(
                sum.solves.verified >= 140,
                "{controller} {name}: {:?}",
                sum.solves
            );
            // both local solvers, warm-started alike, agree at most states
            assert!(
                sum.gap_median < 1e-6,
                "{controller} {name}: median gap {}",
                sum.gap_median
            );
        }
    }
}

#[test]
fn replay_a_real_waffle_mpc_run() {
    let Some(root) =
        common::shared("datasets/turtlebot3/raw/eliud2108__turtlebot3_trayectory/tb3_runs")
    else {
        return;
    };
    check(
        &root.join("compuesta_mpc_20251112_152219.csv"),
        Profile::Waffle,
        true,
    );
}

#[test]
fn replay_a_real_burger_bag() {
    let Some(root) =
        common::shared("datasets/turtlebot3/raw/al415491__IR2121/Teleoperation/scripts")
    else {
        return;
    };
    check(
        &root.join("rosbag2_2023_09_29-08_04_04"),
        Profile::Burger,
        false,
    );
}

#[test]
fn a_critic_fitted_on_waffle_runs_changes_the_episode_cost() {
    let Some(root) =
        common::shared("datasets/turtlebot3/raw/eliud2108__turtlebot3_trayectory/tb3_runs")
    else {
        return;
    };
    let mut all = Vec::new();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for f in files.iter().filter(|f| {
        f.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("compuesta_mpc")
    }) {
        let prep = prepare(f, &PrepareOptions::default(), 0.1).unwrap();
        for seg in &prep.segments {
            let (t, how) = transitions(seg, seg.pose(seg.len() - 1));
            assert_eq!(how, "logged command");
            all.extend(t);
        }
    }
    assert!(all.len() > 5000);
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let fit = fit_offline(&all, mpcrl::cost::Features::Quadratic, &w, 0.95, 1e-6, 5000).unwrap();
    assert!(fit.converged, "{fit:?}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("critic.json");
    std::fs::write(&path, serde_json::to_string(&fit).unwrap()).unwrap();
    for controller in [Controller::Rql, Controller::Sql] {
        let raw = RawEpisode {
            controller: Some(controller),
            backend: Some(BackendKind::Sqp),
            horizon_steps: Some(12.0),
            pred_step: Some(0.2),
            duration: Some(10.0),
            ..RawEpisode::default()
        };
        let base = run(&raw.clone().validate("t").unwrap()).unwrap();
        let with = run(&RawEpisode {
            critic: Some(path.display().to_string()),
            ..raw
        }
        .validate("t")
        .unwrap())
        .unwrap();
        let rel = (with.accumulated_cost - base.accumulated_cost).abs() / base.accumulated_cost;
        assert!(
            rel > 1e-6,
            "{controller}: the fitted critic left the cost at {}",
            base.accumulated_cost
        );
        assert_eq!(with.critic.as_ref().unwrap().theta.len(), 15);
    }
}
