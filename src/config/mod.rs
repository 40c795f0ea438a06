//! The experiment file: its form ([`ExperimentConfig`], with its `[replay]` and `[plant]`
//! tables), its checks, the sources of its settings ([`sources`]) and the default experiment
//! compiled in. Running one is [`crate::experiment`]'s. The study file's form, with its primary
//! analysis's, is [`study`].

mod check;
pub(crate) use check::pose_key;
pub mod sources;
pub mod study;

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{BackendKind, BackendSettings};
use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::cost::Features;
use crate::episode::RawEpisode;
use crate::input::InputError;
use crate::model::Profile;

/// Most episodes an experiment may plan (counting every RQL/SQL episode twice, for its online
/// and pre-trained critics): 10⁶ (the default protocol's 696 episodes take about 80 s on 2
/// cores, so 10⁶ would take about 32 hours).
pub const MAX_EPISODES: usize = 1_000_000;

/// The most steps a run keeps in memory, episodes × steps (about 180 bytes a step, 1.8 GB).
pub const MAX_RUN_STEPS: usize = 10_000_000;

/// The default experiment, compiled in (`experiments/paper.toml`).
pub const PAPER_TOML: &str = include_str!("../../experiments/paper.toml");

/// A horizon in whole milliseconds: the integer key of groups.
pub fn horizon_ms(horizon_s: f64) -> u32 {
    (horizon_s * 1000.0).round() as u32
}

/// The replay section of an experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplaySection {
    /// Dataset path, or `default` (embedded).
    pub dataset: String,
    /// Goal pose, or absent for the recording's last pose.
    pub goal: Option<Vec<f64>>,
    /// Controllers.
    pub controllers: Vec<Controller>,
    /// Horizons [s].
    pub horizons_s: Vec<f64>,
}

/// A calibrated plant as written in an experiment (`[plant]`): the actuator and where it was
/// identified.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Pure delay [s].
    pub delay_s: f64,
    /// Time constants of v and ω [s].
    pub lag_s: [f64; 2],
    /// Gains of v and ω.
    pub gain: [f64; 2],
    /// Where the numbers come from (the identification's command and group).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

impl PlantSection {
    /// The actuator it names.
    pub fn actuator(&self) -> crate::plant::Actuator {
        crate::plant::Actuator {
            delay_s: self.delay_s,
            lag_s: self.lag_s,
            gain: self.gain,
        }
    }
}

/// An experiment as written in TOML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name: the report goes to `reports/<name>/` by default.
    pub name: String,
    /// Controllers.
    pub controllers: Vec<Controller>,
    /// Backends.
    pub backends: Vec<BackendKind>,
    /// Horizons in seconds (N = horizon / pred_step).
    pub horizons_s: Vec<f64>,
    /// Euler prediction step [s].
    pub pred_step: f64,
    /// Control period [s].
    pub dt: f64,
    /// Episode length [s].
    pub duration: f64,
    /// Goal pose.
    pub goal: Vec<f64>,
    /// Start poses.
    pub starts: Vec<Vec<f64>>,
    /// Seeded runs per start.
    pub runs: usize,
    /// Base seed.
    pub seed: u64,
    /// Measurement noise [m, rad].
    pub noise_std: Vec<f64>,
    /// Actuator time constant of the default model plant [s]; absent when `[plant]` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuator_lag: Option<f64>,
    /// A calibrated plant in place of `actuator_lag`: delay, lags and gains of v and ω (the
    /// fragment `mpcrl dataset identify` writes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<PlantSection>,
    /// Runs like repeated robot runs: each (start, run) draws its actuator from a per-recording
    /// identification ([`crate::plant::draws`]), in place of `actuator_lag` and `[plant]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_draws: Option<crate::plant::draws::PlantDraws>,
    /// Running-cost weights.
    pub weights: Vec<f64>,
    /// Discount.
    pub gamma: f64,
    /// Robot limits.
    pub profile: Profile,
    /// Critic buffer M.
    pub critic_buffer: usize,
    /// Critic features.
    pub critic_features: Features,
    /// Critic ridge.
    pub critic_ridge: f64,
    /// Critic update period in control steps (default 1: every step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_period: Option<usize>,
    /// Initial critic weights (default `running-cost`: Q̂ = ρ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_init: Option<crate::episode::CriticInit>,
    /// Fit the critic's weights inside [lo, hi] instead of the ridge (rcognita: [0, 1000]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_bounds: Option<Vec<f64>>,
    /// A critic file (`mpcrl critic fit`) with the initial weights of every RQL/SQL episode;
    /// overrides `critic_init`, and its features must equal `critic_features`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_file: Option<String>,
    /// Backends on which RQL/SQL also run with a critic pre-trained on earlier episodes.
    #[serde(default)]
    pub pretrained_backends: Vec<BackendKind>,
    /// RQL/SQL critics that never update, in every episode but the warm-ups (which learn the
    /// weights a pre-trained episode then keeps): baselines that separate learning from
    /// structure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_frozen: Option<bool>,
    /// A factor κ on the initial critic weights, in every episode but the warm-ups (with
    /// `critic_frozen` and `critic_init = "running-cost"`, RQL is MPC with a terminal cost κ·ρ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_init_scale: Option<f64>,
    /// Which action a critic sample pairs with its state (default `applied`; rcognita's
    /// `previous-action`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_pairing: Option<crate::critic::CriticPairing>,
    /// Learning across episodes: from each start and run, K episodes in a row, each starting
    /// with the critic weights the previous one ended with (RQL/SQL with an online critic; MPC
    /// runs the same K seeds for pairing). Absent: one episode. The report's groups use the
    /// first episode of each chain; its learning section every one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learning_episodes: Option<usize>,
    /// Every how many steps of run 0 a state is re-solved by every backend (0: no probes).
    #[serde(default)]
    pub probe_every: usize,
    /// Backend settings: a table per backend (`[backend.nelder-mead]`), each field replacing
    /// that backend's default; the fields are the backend's typed settings.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub backend: BTreeMap<BackendKind, serde_json::Map<String, serde_json::Value>>,
    /// Replay section.
    #[serde(default)]
    pub replay: Option<ReplaySection>,
    /// A baseline to set the claims' verdicts beside: another experiment file (`.toml`,
    /// relative to this file's folder), run into `<out>/baseline`, or a report folder holding
    /// its report.json.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
    /// Wall-time limit of each actor solve [s] (default none).
    #[serde(default)]
    pub deadline: Option<f64>,
    /// Largest accepted |ϑᵢ| of a critic update (default 1e6).
    #[serde(default)]
    pub critic_max_weight: Option<f64>,
    /// Faults injected into every backend's results (for testing the harness).
    #[serde(default)]
    pub faults: Option<mpcrl_solvers::Faults>,
    /// The harness's relative stationarity tolerance of verification, the same for every
    /// backend (default 1e-6).
    #[serde(default)]
    pub stationarity_tol: Option<f64>,
    /// Where each setting comes from: the paper, rcognita, or this project's choice
    /// ([`sources`]).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub sources: sources::Sources,
}

impl ExperimentConfig {
    /// Parses TOML text; `origin` names the source in errors.
    pub fn parse(origin: &str, text: &str) -> Result<Self, InputError> {
        let c: ExperimentConfig = toml::from_str(text).map_err(|e| InputError::Syntax {
            path: origin.to_string(),
            msg: e.to_string(),
        })?;
        c.check(origin)?;
        Ok(c)
    }

    /// The experiment at `path` (None: the embedded paper protocol), where it came from (for
    /// errors and the report), and the sha256 of its bytes.
    pub fn source(
        path: Option<&Path>,
    ) -> Result<(Self, String, crate::environment::FileDigest), InputError> {
        match path {
            Some(p) => {
                let origin = p.display().to_string();
                let text = crate::input::read_text(p)?;
                let digest = crate::environment::digest_bytes(&origin, text.as_bytes());
                Ok((Self::parse(&origin, &text)?, origin, digest))
            }
            None => {
                let origin = "experiments/paper.toml (embedded)".to_string();
                let digest = crate::environment::digest_bytes(
                    "embedded:experiments/paper.toml",
                    PAPER_TOML.as_bytes(),
                );
                Ok((Self::parse(&origin, PAPER_TOML)?, origin, digest))
            }
        }
    }

    /// Reads a TOML file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let p = path.display().to_string();
        let text = crate::input::read_text(path)?;
        Self::parse(&p, &text)
    }

    /// The harness's stationarity tolerance (the default when unset).
    pub fn stationarity_tol(&self) -> f64 {
        self.stationarity_tol
            .unwrap_or(crate::runner::DEFAULT_STATIONARITY_TOL)
    }

    /// Settings of a backend as configured: its defaults with the fields of its
    /// `[backend.<name>]` table. The error names the table's bad field.
    pub fn backend_settings(&self, kind: BackendKind) -> Result<BackendSettings, InputError> {
        match self.backend.get(&kind) {
            None => Ok(BackendSettings::default_for(kind)),
            Some(table) => BackendSettings::with_overrides(kind, table)
                .map_err(|e| InputError::field("experiment", format!("backend.{kind}"), e)),
        }
    }

    pub(crate) fn episode_raw(
        &self,
        controller: Controller,
        backend: BackendKind,
        horizon_s: f64,
        start: usize,
        seed: u64,
    ) -> RawEpisode {
        RawEpisode {
            controller: Some(controller),
            backend: Some(backend),
            horizon: Some(horizon_s),
            dt: Some(self.dt),
            pred_step: Some(self.pred_step),
            weights: Some(self.weights.clone()),
            gamma: Some(self.gamma),
            start: Some(self.starts[start].clone()),
            goal: Some(self.goal.clone()),
            duration: Some(self.duration),
            profile: Some(self.profile),
            seed: Some(seed),
            noise_std: Some(self.noise_std.clone()),
            actuator_lag: self.actuator_lag,
            plant: self.plant.as_ref().map(PlantSection::actuator),
            critic_buffer: Some(self.critic_buffer),
            critic_features: Some(self.critic_features),
            critic_ridge: Some(self.critic_ridge),
            critic_period: self.critic_period,
            critic_init: self.critic_init,
            critic_bounds: self.critic_bounds.clone(),
            critic: self.critic_file.clone(),
            critic_frozen: self.critic_frozen,
            critic_init_scale: self.critic_init_scale,
            critic_pairing: self.critic_pairing,
            deadline: self.deadline,
            critic_max_weight: self.critic_max_weight,
            faults: self.faults.clone(),
            stationarity_tol: self.stationarity_tol,
            ..RawEpisode::default()
        }
    }
}
