//! Experiment files through the planner: parse, check, plan (episodes, ids, settings), the tune
//! sweep over the file's own horizons and steps, never panic, and each input within a time
//! budget, so that a file whose plan is too large to make quickly is found (as a crash).
#![no_main]
use std::time::{Duration, Instant};

use libfuzzer_sys::fuzz_target;
use mpcrl::config::ExperimentConfig;
use mpcrl::experiment::plan;
use mpcrl::tune::{sweep, TuneOptions};

/// Time a valid input may take to be planned (the limits keep any plan far below it).
const BUDGET: Duration = Duration::from_secs(1);

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let t0 = Instant::now();
    let Ok(c) = ExperimentConfig::parse("fuzz", text) else { return };
    if let Ok((p1, p2)) = plan(&c, "fuzz") {
        assert!(p1.len() + p2.len() <= mpcrl::config::MAX_EPISODES);
    }
    let o = TuneOptions {
        horizons: c.horizons_s.clone(),
        pred_steps: vec![c.pred_step, c.dt],
        latency_budget: c.dt,
        out: std::path::PathBuf::from("unused"),
        jobs: 1,
        experiment_digest: None,
        shard: None,
        progress: None,
    };
    let _ = sweep(&c, "fuzz", &o);
    let took = t0.elapsed();
    assert!(took < BUDGET, "planning took {took:?} (budget {BUDGET:?})");
});
