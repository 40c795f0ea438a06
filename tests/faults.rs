//! Faults injected into the backends never reach the plant; deadlines hold; a diverging critic
//! is rejected; the report counts all of it.

use mpcrl::actor::Controller;
use mpcrl::episode::{run, EpisodeResult, RawEpisode};
use mpcrl::solvers::{BackendKind, Faults};

fn raw(controller: Controller, backend: BackendKind, n: f64, duration: f64) -> RawEpisode {
    RawEpisode {
        controller: Some(controller),
        backend: Some(backend),
        horizon_steps: Some(n),
        pred_step: Some(0.2),
        duration: Some(duration),
        ..RawEpisode::default()
    }
}

fn check_actions(res: &EpisodeResult) {
    let lim = res.config.profile.limits();
    for r in &res.records {
        assert!(
            r.action.iter().all(|v| v.is_finite()),
            "non-finite action sent at t = {}",
            r.t
        );
        assert!(
            r.action[0].abs() <= lim.v_max && r.action[1].abs() <= lim.omega_max,
            "out-of-bounds action at t = {}",
            r.t
        );
    }
}

#[test]
fn injected_faults_fall_back_and_are_counted() {
    let cases = [
        (
            Faults {
                fail_every: 3,
                ..Faults::default()
            },
            "failed",
        ),
        (
            Faults {
                nan_every: 4,
                ..Faults::default()
            },
            "",
        ),
        (
            Faults {
                out_of_bounds_every: 5,
                ..Faults::default()
            },
            "",
        ),
    ];
    for backend in [BackendKind::Sqp, BackendKind::Lbfgs] {
        for (faults, status) in &cases {
            let every = faults.fail_every + faults.nan_every + faults.out_of_bounds_every;
            let mut r = raw(Controller::Mpc, backend, 6.0, 6.0);
            r.faults = Some(faults.clone());
            let res = run(&r.validate("test").unwrap()).unwrap();
            check_actions(&res);
            assert_eq!(res.fallbacks, 60 / every, "{backend} {faults:?}");
            for (k, rec) in res.records.iter().enumerate() {
                assert_eq!(rec.fallback, (k as u64 + 1) % every == 0, "step {k}");
                if rec.fallback && !status.is_empty() {
                    assert_eq!(rec.status, *status);
                }
            }
            // the episode still makes progress toward the goal
            assert!(
                res.final_distance < 2.8,
                "{backend} {faults:?}: {}",
                res.final_distance
            );
        }
    }
}

#[test]
fn a_fallback_applies_the_shifted_previous_action() {
    let mut r = raw(Controller::Mpc, BackendKind::Sqp, 6.0, 3.0);
    let clean = run(&r.clone().validate("t").unwrap()).unwrap();
    r.faults = Some(Faults {
        nan_every: 10,
        ..Faults::default()
    });
    let res = run(&r.validate("t").unwrap()).unwrap();
    // steps before the first fault are identical; at the fault the action is not NaN
    for k in 0..9 {
        assert_eq!(res.records[k].action, clean.records[k].action);
    }
    assert!(res.records[9].fallback);
    check_actions(&res);
}

#[test]
fn deadlines_bound_every_backend() {
    for backend in BackendKind::ALL {
        let mut r = raw(Controller::Sql, backend, 12.0, 2.0);
        r.deadline = Some(2e-4);
        let res = run(&r.validate("t").unwrap()).unwrap();
        check_actions(&res);
        assert!(
            res.status_counts.get("deadline").copied().unwrap_or(0) > 0,
            "{backend}: {:?}",
            res.status_counts
        );
        assert_eq!(
            res.fallbacks, 0,
            "{backend}: a deadline iterate is feasible and usable"
        );
        // the solve stops near the limit (generous margin for a shared machine)
        assert!(
            res.latency_s.median < 5e-3,
            "{backend}: median {}",
            res.latency_s.median
        );
    }
}

#[test]
fn a_diverging_critic_is_rejected_and_sql_keeps_running() {
    let mut r = raw(Controller::Sql, BackendKind::Sqp, 4.0, 5.0);
    r.critic_max_weight = Some(11.0); // Q̂ = ρ starts at 10 on y²: most updates grow beyond it
    let res = run(&r.validate("t").unwrap()).unwrap();
    let c = res.critic.as_ref().unwrap();
    assert!(c.rejected > 0, "{c:?}");
    assert!(c.theta.iter().all(|v| v.abs() <= 11.0));
    assert_eq!(res.records.len(), 50);
    check_actions(&res);
}

#[test]
fn the_report_counts_fallbacks_rejections_and_deadline_misses() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("f.toml");
    std::fs::write(
        &cfg,
        r#"
name = "faults"
controllers = ["rql"]
backends = ["sqp"]
horizons_s = [0.4]
pred_step = 0.1
dt = 0.1
duration = 2.0
goal = [0.0, 0.0, 0.0]
starts = [[-2.0, -2.0, 0.0]]
runs = 1
seed = 0
noise_std = [0.0, 0.0]
actuator_lag = 0.0
weights = [1.0, 10.0, 1.0, 0.0, 0.0]
gamma = 1.0
profile = "paper"
critic_buffer = 10
critic_features = "quadratic"
critic_ridge = 100.0
critic_max_weight = 11.0
[faults]
fail_every = 4
slow_every = 10
slow_s = 0.12
"#,
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
            "--jobs",
            "1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let g = &r["groups"][0];
    assert_eq!(g["fallbacks"], 5);
    assert_eq!(g["status_counts"]["failed"], 5);
    assert_eq!(g["deadline_misses"], 2);
    assert!(g["critic_stats"]["rejected"].as_u64().unwrap() > 0);
}
