//! Faults injected into the backends never reach the plant; deadlines hold; a diverging critic
//! is rejected; the report counts all of it.

mod common;

use mpcrl::actor::Controller;
use mpcrl::episode::{run, EpisodeResult, RawEpisode};
use mpcrl::runner::Status;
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
            Some(Status::Failed),
        ),
        (
            Faults {
                nan_every: 4,
                ..Faults::default()
            },
            None,
        ),
        (
            Faults {
                out_of_bounds_every: 5,
                ..Faults::default()
            },
            None,
        ),
    ];
    for backend in [BackendKind::SQP, BackendKind::LBFGS] {
        let clean = run(&raw(Controller::Mpc, backend, 6.0, 6.0)
            .validate("test")
            .unwrap())
        .unwrap();
        let start = clean.config.start[0].hypot(clean.config.start[1]);
        for (faults, status) in &cases {
            let every = faults.fail_every + faults.nan_every + faults.out_of_bounds_every;
            let mut r = raw(Controller::Mpc, backend, 6.0, 6.0);
            r.faults = Some(faults.clone());
            let res = run(&r.validate("test").unwrap()).unwrap();
            check_actions(&res);
            assert_eq!(res.fallbacks, 60 / every, "{backend} {faults:?}");
            for (k, rec) in res.records.iter().enumerate() {
                assert_eq!(
                    rec.fallback,
                    (k as u64 + 1).is_multiple_of(every),
                    "step {k}"
                );
                if rec.fallback {
                    assert!(
                        !rec.solve.verified,
                        "step {k}: a corrupted solve is never verified"
                    );
                    if let Some(st) = status {
                        assert_eq!(rec.solve.status, *st);
                    }
                }
            }
            assert_eq!(res.solves.failures, 60 / every, "{backend} {faults:?}");
            if status.is_none() {
                // NaN or out-of-bounds actions under a `converged` claim
                assert_eq!(
                    res.solves.claimed_not_verified,
                    60 / every,
                    "{backend} {faults:?}: {:?}",
                    res.solves
                );
            }
            // the episode still makes the progress of the clean one: 6 s at most 0.22 m/s cover
            // at most 1.32 m, and the clean episode ends 1.27 m closer than it started
            assert!(
                (res.final_distance - clean.final_distance).abs() < 0.05
                    && res.final_distance < start - 1.0,
                "{backend} {faults:?}: {} (clean {}, start {start})",
                res.final_distance,
                clean.final_distance
            );
        }
    }
}

#[test]
fn a_fallback_applies_the_shifted_previous_action() {
    let mut r = raw(Controller::Mpc, BackendKind::SQP, 6.0, 3.0);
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

/// A deadline of 1 µs is shorter than any iteration at N = 12 (an exact Hessian alone takes
/// several µs), so every backend reaches it, whatever the machine's speed: sqp-rti at its
/// initialisation (the first step of the episode), every other backend at every step. That it
/// stops the solve is seen in the iterations, not the clock: at most one where the same step
/// without a deadline takes more.
#[test]
fn deadlines_bound_every_backend() {
    for backend in BackendKind::all() {
        let mut r = raw(Controller::Sql, backend, 12.0, 2.0);
        let clean = run(&r.clone().validate("t").unwrap()).unwrap();
        r.deadline = Some(1e-6);
        let res = run(&r.validate("t").unwrap()).unwrap();
        check_actions(&res);
        assert!(
            res.solves
                .claimed
                .get(&Status::Deadline)
                .copied()
                .unwrap_or(0)
                > 0,
            "{backend}: {:?}",
            res.solves
        );
        assert_eq!(
            res.fallbacks, 0,
            "{backend}: a deadline iterate is feasible and usable"
        );
        // each solve the deadline stopped ended at its first check, where the clean one went on
        let mut stopped = 0;
        for (k, rec) in res.records.iter().enumerate() {
            if rec.solve.status == Status::Deadline {
                assert!(rec.solve.iterations <= 1, "{backend} step {k}: {rec:?}");
                stopped += u64::from(clean.records[k].solve.iterations > 1);
            }
        }
        assert!(stopped > 0, "{backend}: no solve was cut short");
    }
}

#[test]
fn a_diverging_critic_is_rejected_and_sql_keeps_running() {
    let mut r = raw(Controller::Sql, BackendKind::SQP, 4.0, 5.0);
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
        common::experiment(
            &[
                ("name", "\"faults\""),
                ("controllers", "[\"rql\"]"),
                ("horizons_s", "[0.4]"),
                ("starts", "[[-2.0, -2.0, 0.0]]"),
                ("noise_std", "[0.0, 0.0]"),
                ("actuator_lag", "0.0"),
                ("critic_max_weight", "11.0"),
            ],
            "[faults]\nfail_every = 4\nslow_every = 10\nslow_s = 0.5\nfalse_converged_every = 7\n",
        ),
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
    assert_eq!(g["solves"]["claimed"]["failed"], 5);
    // two false convergence claims (solves 7 and 14): counted, not verified, failures
    assert_eq!(g["solves"]["claimed_not_verified"], 2);
    assert!(
        g["solves"]["failures"].as_u64().unwrap() >= 7,
        "{}",
        g["solves"]
    );
    assert!(g["success_rate"].as_f64().unwrap() <= 13.0 / 20.0 + 1e-12);
    assert_eq!(g["deadline_misses"], 2);
    assert!(g["critic_stats"]["rejected"].as_u64().unwrap() > 0);
}

#[test]
fn a_false_convergence_claim_is_counted_as_claimed_not_verified() {
    // the wrapper returns the centre of the box (zero actions, not stationary away from the goal)
    // with its true objective and claims convergence on every 3rd solve: only the harness's
    // stationarity check can see through it
    for backend in [BackendKind::SQP, BackendKind::LBFGS, BackendKind::PANOC] {
        let mut r = raw(Controller::Mpc, backend, 6.0, 3.0);
        r.faults = Some(Faults {
            false_converged_every: 3,
            ..Faults::default()
        });
        let res = run(&r.validate("t").unwrap()).unwrap();
        check_actions(&res);
        let s = &res.solves;
        assert_eq!(s.solves, 30);
        assert_eq!(s.claimed_not_verified, 10, "{backend}: {s:?}");
        assert_eq!(s.verified, 20, "{backend}: {s:?}");
        assert!((s.success_rate - 20.0 / 30.0).abs() < 1e-12);
        for (k, rec) in res.records.iter().enumerate() {
            let faulty = (k + 1) % 3 == 0;
            assert_eq!(rec.solve.status, Status::Converged, "step {k}");
            assert_eq!(rec.solve.verified, !faulty, "{backend} step {k}");
        }
    }
}

#[test]
fn replays_and_reports_count_false_claims_too() {
    use mpcrl::replay::{self, Goal, ReplayConfig};
    let cfg = ReplayConfig {
        controller: Controller::Mpc,
        backends: vec![BackendKind::SQP, BackendKind::LBFGS],
        horizon_steps: 6,
        dt: 0.1,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        profile: mpcrl::model::Profile::Paper,
        goal: Goal::Pose([0.0; 3]),
        critic: None,
        prepare: Default::default(),
        max_steps: Some(40),
        settings: Vec::new(),
        tol: mpcrl::runner::DEFAULT_STATIONARITY_TOL,
        cold_every: 0,
        faults: Some(Faults {
            out_of_bounds_every: 4,
            ..Faults::default()
        }),
    };
    let res = replay::run(std::path::Path::new("default"), &cfg).unwrap();
    for (k, s) in &res.summary {
        assert_eq!(s.solves.solves, 40);
        // every 4th solve returns an out-of-bounds point under the backend's own claim
        let faulty: Vec<_> = res
            .steps
            .iter()
            .enumerate()
            .filter(|(i, _)| (i + 1) % 4 == 0)
            .map(|(_, st)| &st.backends[k])
            .collect();
        assert!(faulty.iter().all(|b| !b.solve.verified), "{k}");
        let lies = res
            .steps
            .iter()
            .map(|st| &st.backends[k])
            .filter(|b| b.solve.status == mpcrl::runner::Status::Converged && !b.solve.verified)
            .count() as u64;
        assert_eq!(s.solves.claimed_not_verified, lies, "{k}: {:?}", s.solves);
        let faulty_converged = faulty
            .iter()
            .filter(|b| b.solve.status == mpcrl::runner::Status::Converged)
            .count() as u64;
        assert!(lies >= faulty_converged && faulty_converged > 0, "{k}");
        assert!(s.solves.failures >= 10, "{k}: {:?}", s.solves);
        assert!(s.solves.success_rate <= 0.75 + 1e-12);
    }
    for st in &res.steps {
        for b in st.backends.values() {
            assert!(b.action[0].abs() <= 0.22, "out-of-bounds action applied");
        }
    }
}

#[test]
fn with_one_action_per_horizon_the_fallback_is_the_previous_action() {
    // N = 1: the shifted warm start is the previous action itself, so the fallback sent at a
    // corrupted solve is exactly the action of the step before (already within the limits)
    let mut r = raw(Controller::Mpc, BackendKind::SQP, 1.0, 3.0);
    r.faults = Some(Faults {
        nan_every: 5,
        ..Faults::default()
    });
    let res = run(&r.validate("t").unwrap()).unwrap();
    check_actions(&res);
    let mut seen = 0;
    for k in 1..res.records.len() {
        if res.records[k].fallback {
            assert_eq!(res.records[k].action, res.records[k - 1].action, "step {k}");
            seen += 1;
        }
    }
    assert_eq!(seen, 6);
    // and the first action of an episode that starts with a fault is zero (no previous action)
    let mut r = raw(Controller::Mpc, BackendKind::SQP, 1.0, 0.5);
    r.faults = Some(Faults {
        nan_every: 1,
        ..Faults::default()
    });
    let res = run(&r.validate("t").unwrap()).unwrap();
    assert!(res
        .records
        .iter()
        .all(|s| s.fallback && s.action == [0.0, 0.0]));
}
