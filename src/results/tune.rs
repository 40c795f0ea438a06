//! What `mpcrl tune` finds (tune.json): accumulated cost against per-step latency per
//! controller, backend, horizon and prediction step, the Pareto front, and the recommendation
//! under a latency budget. [`crate::tune`] runs it; its Markdown and [`crate::figures`] read it.

use serde::{Deserialize, Serialize};

use crate::actor::Controller;

/// One (controller, backend, horizon, prediction step).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TunePoint {
    /// Controller.
    pub controller: Controller,
    /// Backend.
    pub backend: mpcrl_solvers::BackendKind,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Prediction step [s].
    pub pred_step: f64,
    /// N.
    pub horizon_steps: usize,
    /// Mean accumulated cost.
    pub cost_mean: f64,
    /// Median per-step latency [s].
    pub latency_p50_s: f64,
    /// 95th-percentile per-step latency [s].
    pub latency_p95_s: f64,
    /// 99th-percentile per-step latency [s].
    #[serde(default)]
    pub latency_p99_s: f64,
    /// Largest per-step latency [s].
    #[serde(default)]
    pub latency_max_s: f64,
    /// The control period the latencies are held to [s].
    #[serde(default)]
    pub dt_s: f64,
    /// Steps whose solve took longer than the control period.
    #[serde(default)]
    pub deadline_misses: usize,
    /// Steps (solves) in all.
    #[serde(default)]
    pub steps: u64,
    /// Episodes that stabilised ÷ episodes.
    pub stabilised_fraction: f64,
    /// Verified solves ÷ solves (the harness's check).
    pub success_rate: f64,
    /// On the Pareto front of (p95 latency, cost).
    pub pareto: bool,
}

/// The tuning result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tune {
    /// Latency budget on the p95 per-step latency [s].
    pub latency_budget_s: f64,
    /// Every point.
    pub points: Vec<TunePoint>,
    /// The lowest-cost point within the budget.
    pub recommended: Option<TunePoint>,
    /// The lowest-cost point within the budget per controller.
    pub recommended_per_controller: Vec<TunePoint>,
    /// Episodes run in all.
    pub episodes: usize,
    /// The machine and build.
    pub environment: crate::environment::Environment,
    /// The experiment file's digest.
    pub provenance: crate::environment::Provenance,
}
