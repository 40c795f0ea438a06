//! The report's types. Maps are keyed by typed values (backend kind, status); horizons carry an
//! integer key in milliseconds beside the value in seconds.

use std::collections::BTreeMap;

use mpcrl_solvers::{BackendKind, BackendSettings};
use serde::{Deserialize, Serialize};

use crate::accuracy::EqualAccuracy;
use crate::actor::Controller;
use crate::claims::Claims;
use crate::config::ExperimentConfig;
use crate::environment::{Environment, Provenance};
use crate::replay::BackendSummary;
use crate::results::{CriticMode, ProbeGaps, RunCounts};
use crate::runner::SolveCounts;
use crate::stats::{Interval, Latency, Summary};

/// Version of the report schema; bumped on any incompatible change.
pub const SCHEMA_VERSION: u32 = 3;
pub use crate::episode::{STABLE_DISTANCE_M, STABLE_HEADING_RAD};

/// Critic statistics of a group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CriticStats {
    /// Mean over episodes of the TD rms, per second of episode time: [t, mean].
    pub td_rms_over_time: Vec<[f64; 2]>,
    /// Mean over episodes of the final weights.
    pub final_theta_mean: Vec<f64>,
    /// Accepted updates (all episodes).
    pub updates: u64,
    /// Rejected updates (all episodes).
    pub rejected: u64,
    /// The critic's per-episode diagnostics over the group (None for episode files without
    /// them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<CriticDiagnostics>,
}

/// The per-episode critic diagnostics of a group's episodes, averaged (episode files carry each
/// episode's own; `episodes.csv` has them per episode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CriticDiagnostics {
    /// Episodes with diagnostics.
    pub episodes: usize,
    /// Mean over episodes of Σ‖ϑ_new − ϑ_old‖₂.
    #[serde(with = "crate::nonfinite")]
    pub weight_change_total_mean: f64,
    /// Mean over episodes of the RMS TD residual on held-out transitions.
    #[serde(with = "crate::nonfinite")]
    pub heldout_td_rms_mean: f64,
    /// Mean over episodes of the RMS of Q̂ − Monte-Carlo return (first half of each episode).
    #[serde(with = "crate::nonfinite")]
    pub q_return_rms_mean: f64,
    /// Mean over episodes of the correlation of Q̂ with the Monte-Carlo return.
    #[serde(with = "crate::nonfinite")]
    pub q_return_corr_mean: f64,
    /// The smallest eigenvalue of the critic's action block over every episode.
    #[serde(with = "crate::nonfinite")]
    pub action_eig_min: f64,
    /// Episodes in which the action block was indefinite at some update (smallest eigenvalue
    /// below 0: the actor's objective not convex in u).
    pub indefinite_episodes: usize,
}

/// Statistics of one (controller, backend, horizon, critic mode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Controller.
    pub controller: Controller,
    /// Backend.
    pub backend: BackendKind,
    /// Horizon [ms] (the integer key).
    pub horizon_ms: u32,
    /// Horizon [s].
    pub horizon_s: f64,
    /// N.
    pub horizon_steps: usize,
    /// Critic mode.
    pub critic: CriticMode,
    /// Episodes (starts × runs).
    pub episodes: usize,
    /// Accumulated cost over episodes.
    pub accumulated_cost: Summary,
    /// Control effort Σ(v² + ω²)·δ over episodes (see [`EpisodeResult::control_effort`]).
    ///
    /// [`EpisodeResult::control_effort`]: crate::episode::EpisodeResult::control_effort
    pub control_effort: Summary,
    /// Stabilisation time over the episodes that stabilised (None if none did).
    pub stabilisation_time_s: Option<Summary>,
    /// Episodes that stabilised (stayed within 0.05 m and 0.1 rad from some time to the end).
    pub stabilised: usize,
    /// Final distance [m].
    pub final_distance: Summary,
    /// Final |heading error| [rad].
    pub final_heading_error: Summary,
    /// Solve latency over all steps.
    pub latency_s: Latency,
    /// The deadline: the control period [s].
    pub deadline_s: f64,
    /// Solves longer than the deadline.
    pub deadline_misses: usize,
    /// Claimed statuses, verified, claimed-but-not-verified and failed solves over all steps.
    pub solves: SolveCounts,
    /// Verified solves ÷ solves.
    pub success_rate: f64,
    /// Mean iterations per solve.
    pub iterations_mean: f64,
    /// Most iterations of a solve.
    pub iterations_max: u64,
    /// Fallback actions applied.
    pub fallbacks: u64,
    /// Objective gap to the best backend on common probe states.
    pub objective_gap: Option<ProbeGaps>,
    /// Critic (RQL/SQL).
    pub critic_stats: Option<CriticStats>,
}

/// One replay (controller, horizon) over the report's dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayGroup {
    /// Controller.
    pub controller: Controller,
    /// Horizon [ms].
    pub horizon_ms: u32,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Dataset source.
    pub dataset: String,
    /// States replayed.
    pub states: usize,
    /// Per backend.
    pub backends: BTreeMap<BackendKind, BackendSummary>,
}

/// The paper's claim (SQL ≤ RQL ≤ MPC in mean accumulated cost) checked per horizon, backend
/// and critic mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FindingRow {
    /// Horizon [s].
    pub horizon_s: f64,
    /// Backend.
    pub backend: BackendKind,
    /// Critic mode of RQL and SQL.
    pub critic: CriticMode,
    /// Mean accumulated cost of MPC.
    pub mpc: f64,
    /// Of RQL.
    pub rql: f64,
    /// Of SQL.
    pub sql: f64,
    /// RQL ≤ MPC.
    pub rql_le_mpc: bool,
    /// SQL ≤ RQL.
    pub sql_le_rql: bool,
}

/// Mean accumulated cost and control effort per start (over its runs), as the paper averages:
/// one row per horizon, critic mode and start, on the experiment's first backend.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartRow {
    /// Horizon [s].
    pub horizon_s: f64,
    /// Backend (the experiment's first).
    pub backend: BackendKind,
    /// Critic mode of RQL and SQL.
    pub critic: CriticMode,
    /// Start index.
    pub start: usize,
    /// Runs averaged.
    pub runs: usize,
    /// Mean accumulated cost of MPC, RQL, SQL (None where a controller did not run).
    pub cost: [Option<f64>; 3],
    /// Mean control effort Σ(v² + ω²)·δ of MPC, RQL, SQL.
    pub effort: [Option<f64>; 3],
}

/// Settings of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// The experiment.
    pub experiment: ExperimentConfig,
    /// Every backend's settings.
    pub backends: BTreeMap<BackendKind, BackendSettings>,
    /// How each backend handled the bounds, written from its settings.
    pub bounds_handling: BTreeMap<BackendKind, String>,
    /// Stabilisation tolerances [m, rad].
    pub stabilisation_tolerance: [f64; 2],
    /// The harness's relative stationarity tolerance (one for every backend).
    pub stationarity_tol: f64,
}

/// The report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Schema version.
    pub schema_version: u32,
    /// Name.
    pub name: String,
    /// Machine and build.
    pub environment: Environment,
    /// The inputs' sha256 digests.
    pub provenance: Provenance,
    /// Settings.
    pub settings: Settings,
    /// How latency was measured, and how parallel episodes affect it.
    pub timing_note: String,
    /// Episode counts of this invocation.
    pub episodes: RunCounts,
    /// Per (controller, backend, horizon, critic mode).
    pub groups: Vec<Group>,
    /// Replays over the dataset.
    pub replay: Vec<ReplayGroup>,
    /// Comparisons at equal accuracy (probes per N, replays).
    pub accuracy: Vec<EqualAccuracy>,
    /// The paper's finding, checked on the means alone (yes/no; the claims below carry the
    /// intervals and verdicts).
    pub paper_finding: Vec<FindingRow>,
    /// The paper's claims as hypotheses with intervals and verdicts ([`crate::claims`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub claims: Option<crate::claims::Claims>,
    /// The claims' verdicts beside a baseline's (the experiment's `baseline`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<crate::claims::compare::Comparison>,
    /// Learning across episodes (`learning_episodes`): cost against the episode index, claims
    /// at the first and the last episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learning: Option<Learning>,
    /// Costs and efforts averaged per start, as the paper averages.
    #[serde(default)]
    pub per_start: Vec<StartRow>,
    /// The live link and timings of a run on a robot (`mpcrl drive`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<crate::results::LiveSummary>,
}

/// The mean accumulated cost at one episode index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearningPoint {
    /// Controller.
    pub controller: Controller,
    /// Backend.
    pub backend: BackendKind,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Index in the chain (0: the first episode).
    pub episode: usize,
    /// Mean accumulated cost over starts and runs, with its interval (starts as clusters).
    pub cost: Interval,
}

/// The learning section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Learning {
    /// Episodes per chain, K.
    pub episodes: usize,
    /// The curve points.
    pub points: Vec<LearningPoint>,
    /// The claims at the first episode of every chain.
    pub first: Option<Claims>,
    /// The claims at the last episode.
    pub last: Option<Claims>,
}
