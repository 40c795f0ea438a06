//! What a run produces, below the code that runs it and the code that reports it: the critic
//! mode of an episode, the stored episode file, the probes' gaps, the run's counts and
//! everything a run hands to its report ([`RunData`]). [`crate::experiment`] makes them;
//! [`crate::report`] and [`crate::figures`] read them.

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

/// A horizon in whole milliseconds: the integer key of groups.
pub fn horizon_ms(horizon_s: f64) -> u32 {
    (horizon_s * 1000.0).round() as u32
}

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
        horizon_ms(self.horizon_s)
    }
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
}
