//! Replays of real recordings, and a critic fitted on real logs.

mod common;

use mpcrl::actor::Controller;
use mpcrl::dataset::PrepareOptions;
use mpcrl::episode::{run, RawEpisode};
use mpcrl::model::Profile;
use mpcrl::replay::{self, Goal, ReplayConfig};
use mpcrl::solvers::BackendKind;

fn config(controller: Controller, profile: Profile) -> ReplayConfig {
    ReplayConfig {
        controller,
        backends: vec![BackendKind::SQP, BackendKind::LBFGS],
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
                assert!(b.solve.objective.is_finite());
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
fn a_critic_fitted_on_waffle_runs_lowers_rql_and_sql_costs_as_readme_says() {
    let Some(root) =
        common::shared("datasets/turtlebot3/raw/eliud2108__turtlebot3_trayectory/tb3_runs")
    else {
        return;
    };
    // README's settings: `critic fit` defaults on all the Waffle runs, then 30 s episodes from
    // (−2, −2, 0), N = 12, sqp, at h = 0.1 s and 0.2 s
    let paths = mpcrl::fit::expand(&[root]).unwrap();
    assert!(paths.len() >= 300, "{} recordings", paths.len());
    let opts = mpcrl::fit::FitOptions {
        prepare: PrepareOptions::default(),
        dt: 0.1,
        goal: Goal::Final,
        features: mpcrl::cost::Features::Quadratic,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 0.95,
        ridge: 1e-6,
        max_sweeps: 5000,
    };
    let fitted = mpcrl::fit::fit(&paths, &opts, |_| {}).unwrap();
    assert!(fitted.fit.converged, "{:?}", fitted.fit);
    assert!(fitted.fit.transitions > 100_000);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("critic.json");
    std::fs::write(&path, serde_json::to_string(&fitted).unwrap()).unwrap();
    let episode = |controller, h: f64, critic: Option<String>| {
        let raw = RawEpisode {
            controller: Some(controller),
            backend: Some(BackendKind::SQP),
            horizon_steps: Some(12.0),
            pred_step: Some(h),
            duration: Some(30.0),
            critic,
            ..RawEpisode::default()
        };
        run(&raw.validate("t").unwrap()).unwrap()
    };
    let fitted_critic = Some(path.display().to_string());
    for h in [0.1, 0.2] {
        let mpc = episode(Controller::Mpc, h, None).accumulated_cost;
        for controller in [Controller::Rql, Controller::Sql] {
            let base = episode(controller, h, None);
            let with = episode(controller, h, fitted_critic.clone());
            assert_eq!(with.critic.as_ref().unwrap().theta.len(), 15);
            // the fitted critic lowers the cost (README: RQL −13 % / −2.5 %, SQL −18 % / −29 %)
            assert!(
                with.accumulated_cost < base.accumulated_cost,
                "{controller} h {h}: fitted {} vs Q̂ = ρ {}",
                with.accumulated_cost,
                base.accumulated_cost
            );
            match controller {
                // RQL then ends below MPC at both steps; SQL stays above MPC
                Controller::Rql => assert!(
                    with.accumulated_cost < mpc,
                    "RQL h {h}: {} vs MPC {mpc}",
                    with.accumulated_cost
                ),
                _ => assert!(
                    with.accumulated_cost > mpc,
                    "SQL h {h}: {} vs MPC {mpc}",
                    with.accumulated_cost
                ),
            }
        }
    }
}
