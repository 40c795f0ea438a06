//! What a run produces, below the code that runs it and the code that reports it: the critic
//! mode of an episode, the stored episode file, the probes' gaps, the run's counts and
//! everything a run hands to its report ([`RunData`]). [`crate::experiment`] makes them;
//! [`crate::report`] and [`crate::figures`] read them.

pub mod bench;
pub mod identify;
pub mod peers;
pub mod predict;
pub mod report;
pub mod study;
pub mod tune;

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;
use serde::{Deserialize, Serialize};

use crate::accuracy::EqualAccuracy;
use crate::actor::Controller;
use crate::config::ExperimentConfig;
use crate::environment::Provenance;
use crate::episode::EpisodeResult;
use crate::replay;

/// How the critic of an episode starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CriticMode {
    /// MPC: no critic.
    None,
    /// Learned online only, from Q̂ = ρ.
    Online,
    /// Started from the final weights of a warm-up episode (another seed, same start).
    Pretrained,
    /// A warm-up episode (its critic pre-trains the `pretrained` episodes).
    Warmup,
}

impl CriticMode {
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            CriticMode::None => "none",
            CriticMode::Online => "online",
            CriticMode::Pretrained => "pretrained",
            CriticMode::Warmup => "warmup",
        }
    }
}

/// What a run on a live robot adds to its episode (`mpcrl drive`): the link and the live
/// timings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveSummary {
    /// DDS domain.
    pub domain: u16,
    /// Where the participant talked: `default` (every interface) or the addresses it was
    /// limited to.
    pub network: String,
    /// Odometry topic.
    pub odom_topic: String,
    /// Command topic.
    pub cmd_topic: String,
    /// The command's ROS 2 type.
    pub cmd_type: String,
    /// Odometry messages received.
    pub odometry_received: usize,
    /// Commands published (zero commands on exit included).
    pub commands_sent: usize,
    /// Commands that had to be clamped or replaced (non-finite) before publishing.
    pub commands_clamped: usize,
    /// Steps whose solve took longer than the deadline (the shifted plan's action was sent).
    pub deadline_misses: usize,
    /// The deadline of a solve [s].
    pub deadline_s: Option<f64>,
    /// End-to-end latency from the odometry stamp used to the command sent [s]: p50, p95, p99,
    /// max (none when no command went out).
    pub odom_to_command_s: Option<[f64; 4]>,
    /// Largest age of the odometry used at a step [s].
    pub max_odometry_age_s: f64,
}

/// What a row of identify.csv or predict.csv groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GroupKind {
    /// Every recording of one robot.
    Robot,
    /// Every recording of one robot under one controller (identify only).
    Controller,
    /// One recording.
    Recording,
}

impl GroupKind {
    /// The name in the CSV tables.
    pub fn name(self) -> &'static str {
        match self {
            GroupKind::Robot => "robot",
            GroupKind::Controller => "controller",
            GroupKind::Recording => "recording",
        }
    }
}

/// The largest episode file read back (10⁶ steps of JSON records, with room).
pub const MAX_EPISODE_FILE: u64 = 1 << 30;

/// A stored episode file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeFile {
    /// Id.
    pub id: String,
    /// Start index.
    pub start: usize,
    /// Run index.
    pub run: usize,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Critic mode.
    pub mode: CriticMode,
    /// Index of the episode in its learning chain (`learning_episodes`; 0 when absent).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub episode: usize,
    /// The result (its `config` is compared on resume).
    pub result: EpisodeResult,
    /// The sha256 of the experiment file the episode was run for (with [`Self::sha256`]: merge
    /// refuses an episode of another experiment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment_sha256: Option<String>,
    /// The sha256 of this file's JSON without this field ([`Self::content_sha256`]): resume and
    /// merge refuse a file edited after it was written ([`Self::check`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
}

fn is_zero(k: &usize) -> bool {
    *k == 0
}

impl EpisodeFile {
    /// Whether the episode counts in a report's groups and studies: every one but the warm-ups
    /// that pre-train critics and the later episodes of learning chains (the report's learning
    /// section has those).
    pub fn in_groups(&self) -> bool {
        self.mode != CriticMode::Warmup && self.episode == 0
    }

    /// The horizon in whole milliseconds.
    pub fn horizon_ms(&self) -> u32 {
        crate::config::horizon_ms(self.horizon_s)
    }

    /// The sha256 of the file's compact JSON with no [`Self::sha256`] (the experiment's digest
    /// included). JSON numbers read back exactly (serde_json's `float_roundtrip`), so a file
    /// read and written again has the same digest.
    pub fn content_sha256(&self) -> String {
        let mut bare = self.clone();
        bare.sha256 = None;
        let text = serde_json::to_vec(&bare).unwrap_or_default();
        crate::environment::sha256_hex(&text)
    }

    /// Sets [`Self::experiment_sha256`] and then [`Self::sha256`]: the last step before the
    /// file is written.
    pub fn seal(&mut self, experiment_sha256: Option<&str>) {
        self.experiment_sha256 = experiment_sha256.map(str::to_string);
        self.sha256 = Some(self.content_sha256());
    }

    /// Refuses a file that was edited after it was written, or whose figures cannot be true:
    /// its digest must match its content, and its result must keep the invariants of
    /// [`EpisodeResult`] ([`check_result`]). The message says what failed.
    pub fn check(&self) -> Result<(), String> {
        match &self.sha256 {
            None => {
                return Err("it has no sha256 (written by an mpcrl before 0.1 digests, or edited):                      remove it to compute the episode again"
                    .into())
            }
            Some(d) if *d != self.content_sha256() => {
                return Err(
                    "its sha256 does not match its content: the file was edited after it was                      written; remove it to compute the episode again"
                        .into(),
                )
            }
            Some(_) => {}
        }
        check_result(&self.result)
    }
}

/// The relative difference |a − b| / max(1, |a|, |b|).
fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1.0)
}

/// The invariants an episode's result keeps (as the harness wrote it): every count within the
/// solves (verified, failures ≤ solves; fallbacks ≤ steps), the accumulated cost finite, ≥ 0
/// and equal to Σ ρ·δ of the kept records, every record's ρ equal to the running cost of its
/// state and action, every action within the episode's profile and every state finite. The
/// message names the first that fails, with bounded numbers.
pub fn check_result(r: &EpisodeResult) -> Result<(), String> {
    use crate::escape::number;
    let c = &r.solves;
    if c.verified > c.solves || c.failures > c.solves || c.claimed_not_verified > c.solves {
        return Err(format!(
            "solves: {} verified, {} failures of {} solves",
            c.verified, c.failures, c.solves
        ));
    }
    if r.fallbacks > r.steps as u64 {
        return Err(format!("{} fallbacks in {} steps", r.fallbacks, r.steps));
    }
    if !(r.accumulated_cost.is_finite() && r.accumulated_cost >= 0.0) {
        return Err(format!(
            "accumulated_cost {} is not a finite number ≥ 0",
            number(r.accumulated_cost)
        ));
    }
    if r.final_state.iter().any(|v| !v.is_finite()) {
        return Err("final_state is not finite".into());
    }
    if r.records.is_empty() {
        return Ok(());
    }
    if r.records.len() != r.steps {
        return Err(format!("{} records for {} steps", r.records.len(), r.steps));
    }
    let cfg = &r.config;
    let lim = cfg.profile.limits();
    let verified = r.records.iter().filter(|k| k.solve.verified).count() as u64;
    if verified != c.verified {
        return Err(format!(
            "solves.verified is {} but {verified} records are verified",
            c.verified
        ));
    }
    let mut sum = 0.0;
    for (k, rec) in r.records.iter().enumerate() {
        let at = |what: String| format!("records[{k}]: {what}");
        if rec.state.iter().any(|v| !v.is_finite()) {
            return Err(at("state is not finite".into()));
        }
        let [v, w] = rec.action;
        let inside = |x: f64, m: f64| x.is_finite() && x.abs() <= m * (1.0 + 1e-9);
        if !inside(v, lim.v_max) || !inside(w, lim.omega_max) {
            return Err(at(format!(
                "action [{}, {}] is outside the `{}` profile's |v| ≤ {}, |ω| ≤ {}",
                number(v),
                number(w),
                cfg.profile.name(),
                lim.v_max,
                lim.omega_max
            )));
        }
        let rho = crate::cost::running_cost(&cfg.weights, &crate::cost::chi(rec.state, rec.action));
        if rel_diff(rec.stage_cost, rho) > 1e-9 {
            return Err(at(format!(
                "stage_cost {} is not ρ(state, action) = {}",
                number(rec.stage_cost),
                number(rho)
            )));
        }
        sum += rec.stage_cost * cfg.dt;
    }
    if rel_diff(r.accumulated_cost, sum) > 1e-9 {
        return Err(format!(
            "accumulated_cost {} is not the sum of the records' ρ·δ, {}",
            number(r.accumulated_cost),
            number(sum)
        ));
    }
    Ok(())
}

/// Objective gaps on common states: every `probe_every`-th state of run 0 of the first
/// backend's episodes, solved cold (from zero) by every backend.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProbeGaps {
    /// Probe states.
    pub probes: usize,
    /// Mean relative gap (J − J_best)/max(1, |J_best|).
    #[serde(with = "crate::nonfinite")]
    pub mean: f64,
    /// Median gap.
    #[serde(with = "crate::nonfinite")]
    pub median: f64,
    /// Largest gap.
    #[serde(with = "crate::nonfinite")]
    pub max: f64,
    /// Probes at which this backend was best (within 1e-9).
    pub best: usize,
    /// Cold probe solves the harness verified.
    pub verified: usize,
}

/// The key of a probe set: controller, horizon [ms], critic mode, backend.
pub type ProbeKey = (Controller, u32, CriticMode, BackendKind);

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunCounts {
    /// Episodes planned.
    pub total: usize,
    /// Computed in this invocation.
    pub computed: usize,
    /// Reused from earlier files.
    pub reused: usize,
}

/// Everything a run produced, before aggregation.
pub struct RunData {
    /// Config.
    pub config: ExperimentConfig,
    /// Episodes (warm-ups included).
    pub episodes: Vec<EpisodeFile>,
    /// Probe gaps.
    pub probes: BTreeMap<ProbeKey, ProbeGaps>,
    /// Replays (controller, horizon, result).
    pub replays: Vec<(Controller, f64, replay::ReplayResult)>,
    /// Comparisons at equal accuracy (probes per N, replays).
    pub accuracy: Vec<EqualAccuracy>,
    /// The inputs' digests.
    pub provenance: Provenance,
    /// Counts.
    pub counts: RunCounts,
    /// The live link and timings, when the episode ran on a robot (`mpcrl drive`).
    pub live: Option<LiveSummary>,
}
