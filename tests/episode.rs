//! Closed-loop episodes on the model plant.

mod common;

use mpcrl::actor::Controller;
use mpcrl::episode::{run, RawEpisode};
use mpcrl::solvers::BackendKind;

fn episode(
    controller: Controller,
    backend: BackendKind,
    n: f64,
    pred_step: f64,
    duration: f64,
) -> RawEpisode {
    RawEpisode {
        controller: Some(controller),
        backend: Some(backend),
        horizon_steps: Some(n),
        pred_step: Some(pred_step),
        start: Some(vec![-2.0, -2.0, 0.0]),
        goal: Some(vec![0.0, 0.0, 0.0]),
        duration: Some(duration),
        ..RawEpisode::default()
    }
}

/// N = 12 actions with a 0.2 s prediction step (2.4 s look-ahead). With h = 0.1 s the same MPC
/// ends in a two-step limit cycle about 0.1 m from the goal (README, "What MPC does").
#[test]
fn mpc_n12_reaches_the_goal_with_sqp_and_lbfgs() {
    for backend in [BackendKind::SQP, BackendKind::LBFGS] {
        let cfg = episode(Controller::Mpc, backend, 12.0, 0.2, 30.0)
            .validate("test")
            .unwrap();
        let res = run(&cfg).unwrap();
        assert_eq!(res.steps, 300);
        assert!(
            res.final_distance < 0.05,
            "{backend}: final distance {} m",
            res.final_distance
        );
        assert_eq!(res.fallbacks, 0);
        // the accumulated cost is Σ ρ(xₖ, uₖ)·dt over the records
        let acc: f64 = res.records.iter().map(|r| r.stage_cost * cfg.dt).sum();
        assert!((acc - res.accumulated_cost).abs() < 1e-9 * acc.max(1.0));
        // the first stage cost is ρ at the start: 1·4 + 10·4 + 0
        assert!((res.records[0].stage_cost - 44.0).abs() < 1e-9);
        for r in &res.records {
            assert!(r.action[0].abs() <= 0.22 && r.action[1].abs() <= 2.48);
        }
    }
}

#[test]
fn every_controller_runs_with_every_backend() {
    for controller in Controller::ALL {
        for backend in BackendKind::all() {
            let cfg = episode(controller, backend, 2.0, 0.1, 1.0)
                .validate("test")
                .unwrap();
            let res = run(&cfg).unwrap();
            assert_eq!(res.records.len(), 10);
            assert!(res.accumulated_cost.is_finite());
            assert_eq!(res.critic.is_some(), controller != Controller::Mpc);
            let total: u64 = res.solves.claimed.values().sum();
            assert_eq!(total, 10);
            assert_eq!(res.solves.solves, 10);
        }
    }
}

#[test]
fn noise_is_seeded() {
    let mut raw = episode(Controller::Mpc, BackendKind::LBFGS, 6.0, 0.1, 2.0);
    raw.noise_std = Some(vec![0.01, 0.02]);
    raw.actuator_lag = Some(0.2);
    raw.seed = Some(5);
    let a = run(&raw.clone().validate("t").unwrap()).unwrap();
    let b = run(&raw.clone().validate("t").unwrap()).unwrap();
    assert_eq!(a.accumulated_cost, b.accumulated_cost);
    raw.seed = Some(6);
    let c = run(&raw.validate("t").unwrap()).unwrap();
    assert_ne!(a.accumulated_cost, c.accumulated_cost);
}

#[test]
fn the_real_time_iteration_takes_one_step_per_control_step() {
    let full = run(&episode(Controller::Mpc, BackendKind::SQP, 12.0, 0.2, 30.0)
        .validate("t")
        .unwrap())
    .unwrap();
    let rti = run(
        &episode(Controller::Mpc, BackendKind::SQP_RTI, 12.0, 0.2, 30.0)
            .validate("t")
            .unwrap(),
    )
    .unwrap();
    // the first step has no previous solution to shift: RTI's initialisation converges it
    // (verified by the harness), every later step is one QP step
    let first = &rti.records[0];
    assert!(first.solve.iterations > 1, "{}", first.solve.iterations);
    assert!(first.solve.verified, "{first:?}");
    assert!(rti.records[1..].iter().all(|r| r.solve.iterations <= 1));
    assert_eq!(rti.fallbacks, 0);
    // one QP step per control step still stabilises, at a cost within the 1 % docs/performance.md
    // states
    assert!(rti.final_distance < 0.05, "{}", rti.final_distance);
    assert!(
        rti.accumulated_cost < 1.01 * full.accumulated_cost,
        "{} vs {}",
        rti.accumulated_cost,
        full.accumulated_cost
    );
}

/// rcognita's pairing: with `critic_pairing = "previous-action"` each critic
/// sample is [xₖ, uₖ₋₁]. With the critic frozen at Q̂ = ρ, the held-out residual of step k is
/// ρ(χₖ₋₁) − γρ(χₖ) − ρ(χₖ₋₁) = −γρ(χₖ), so it shows which action χₖ holds: the previous one
/// under rcognita's pairing, the applied one by default.
#[test]
fn the_critic_pairs_each_state_with_the_previous_or_the_applied_action() {
    use mpcrl::critic::CriticPairing;
    for pairing in [CriticPairing::Applied, CriticPairing::PreviousAction] {
        let mut raw = episode(Controller::Rql, BackendKind::SQP, 4.0, 0.1, 2.0);
        raw.weights = Some(vec![1.0, 10.0, 1.0, 0.5, 0.5]);
        raw.critic_frozen = Some(true);
        raw.critic_pairing = Some(pairing);
        let cfg = raw.validate("test").unwrap();
        let res = run(&cfg).unwrap();
        let w = cfg.weights;
        let rho = |s: [f64; 3], u: [f64; 2]| {
            w[0] * s[0] * s[0]
                + w[1] * s[1] * s[1]
                + w[2] * s[2] * s[2]
                + w[3] * u[0] * u[0]
                + w[4] * u[1] * u[1]
        };
        let mut differ = 0;
        for k in 1..res.records.len() {
            let r = &res.records[k];
            let (applied, previous) = (r.action, res.records[k - 1].action);
            let u = match pairing {
                CriticPairing::Applied => applied,
                CriticPairing::PreviousAction => previous,
            };
            let want = -cfg.gamma * rho(r.state, u);
            let got = r.critic_heldout_td.unwrap();
            assert!(
                (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{pairing:?} step {k}: {got} vs {want}"
            );
            if (rho(r.state, applied) - rho(r.state, previous)).abs() > 1e-6 {
                differ += 1;
            }
        }
        assert!(differ > 5, "the two pairings would not differ: {differ}");
    }
}

/// `mpcrl episode --out` writes the report set a one-episode `mpcrl run` writes: the run of an
/// experiment file written here with the same settings (noise on, so the seed counts)
/// has the same cost, statuses and stabilisation (`report compare` at a cost tolerance of
/// 1e-12 finds no regression), and the set is sealed with its episode file listed.
#[test]
fn an_episode_writes_the_report_set_of_a_one_episode_run() {
    let dir = tempfile::tempdir().unwrap();
    let toml = dir.path().join("one.toml");
    std::fs::write(
        &toml,
        common::experiment(
            &[
                ("name", "\"one\""),
                ("controllers", "[\"rql\"]"),
                ("horizons_s", "[0.5]"),
                ("duration", "6.0"),
                ("goal", "[0.5, 0.0, 0.0]"),
                ("starts", "[[-1.0, -1.0, 0.5]]"),
                ("seed", "7"),
                ("weights", "[1.0, 10.0, 1.0, 0.1, 0.1]"),
            ],
            "",
        ),
    )
    .unwrap();
    let (run, ep) = (dir.path().join("run"), dir.path().join("episode"));
    let r = common::mpcrl(&[
        "run",
        "--config",
        toml.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let e = common::mpcrl(&[
        "episode",
        "--controller",
        "rql",
        "--backend",
        "sqp",
        "--horizon",
        "0.5",
        "--duration",
        "6",
        "--goal",
        "0.5,0,0",
        "--start=-1,-1,0.5",
        "--seed",
        "7",
        "--noise-std",
        "0.005,0.01",
        "--actuator-lag",
        "0.05",
        "--weights",
        "1,10,1,0.1,0.1",
        "--out",
        ep.to_str().unwrap(),
    ]);
    assert!(e.status.success(), "{}", String::from_utf8_lossy(&e.stderr));
    let cmp = common::mpcrl(&[
        "report",
        "compare",
        run.to_str().unwrap(),
        ep.to_str().unwrap(),
        "--cost-tolerance",
        "1e-12",
        "--fail-on-regression",
    ]);
    let text = String::from_utf8_lossy(&cmp.stdout);
    assert!(cmp.status.success(), "{text}");
    assert!(text.contains("| 500 ms | rql | online | sqp |"), "{text}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ep.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["complete"], true);
    assert_eq!(m["command"], "episode");
    assert!(m["files"]
        .as_object()
        .unwrap()
        .contains_key("episodes/rql-sqp-h500ms-s0-r0-online.json"));
}
