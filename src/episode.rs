//! Closed-loop episodes: settings (from the command line or a TOML file), the runner and its
//! result.
//!
//! Each control period δ = `dt` the runner observes the plant, expresses the pose in the goal
//! frame (heading error wrapped into [−π, π]), updates the critic (RQL/SQL, every
//! `critic_period` steps, before the actor), solves the actor problem warm-started by the
//! previous solution shifted one stage (last action repeated), applies u₀ for δ and records the
//! step. An action that is not finite or not within the robot's limits is never sent: the
//! runner falls back to the first action of the shifted previous sequence, saturated, and
//! counts the fallback.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use mpcrl_solvers::{
    make_backend, BackendKind, BackendSettings, FaultInjector, Faults, SolveStatus,
};
use serde::{Deserialize, Serialize};

use crate::actor::{shift_warm_start, ActorProblem, ActorSpec, Controller};
use crate::cost::{chi, running_cost, Critic, Features, CHI};
use crate::critic::{TdCritic, TdSettings};
use crate::model::{to_goal_frame, Pose, Profile};
use crate::plant::{ModelPlant, Plant};
use crate::problem::{self, InputError};
use crate::stats::Latency;

/// Where the critic's weights start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CriticInit {
    /// Q̂ = ρ: the running cost written in the critic's features.
    RunningCost,
    /// All weights zero.
    Zeros,
}

/// Episode settings as written (TOML file or command line), before validation. Every field is
/// optional here; [`RawEpisode::validate`] applies defaults and names the field of any error.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawEpisode {
    /// `mpc`, `rql` or `sql`.
    pub controller: Option<Controller>,
    /// `sqp`, `lbfgs` or `nelder-mead`.
    pub backend: Option<BackendKind>,
    /// Number of actions N.
    pub horizon_steps: Option<f64>,
    /// Horizon in seconds, instead of `horizon_steps`.
    pub horizon: Option<f64>,
    /// Control period δ [s] (default 0.1).
    pub dt: Option<f64>,
    /// Euler prediction step h [s] (default: `dt`).
    pub pred_step: Option<f64>,
    /// diag R over [x, y, θ, v, ω] (default 1, 10, 1, 0, 0).
    pub weights: Option<Vec<f64>>,
    /// Discount factor γ (default 1).
    pub gamma: Option<f64>,
    /// Start pose, world frame (default −2, −2, 0).
    pub start: Option<Vec<f64>>,
    /// Goal pose, world frame (default 0, 0, 0).
    pub goal: Option<Vec<f64>>,
    /// Episode length [s] (default 20).
    pub duration: Option<f64>,
    /// Robot limit profile (default `paper`).
    pub profile: Option<Profile>,
    /// Seed of the measurement noise (default 0).
    pub seed: Option<u64>,
    /// Measurement noise standard deviations [m, rad] (default 0, 0).
    pub noise_std: Option<Vec<f64>>,
    /// Actuator time constant [s] (default 0: none).
    pub actuator_lag: Option<f64>,
    /// Critic replay buffer size M (default 10).
    pub critic_buffer: Option<usize>,
    /// Critic features (default `quadratic`).
    pub critic_features: Option<Features>,
    /// Critic update period in control steps (default 1).
    pub critic_period: Option<usize>,
    /// Ridge toward the previous critic weights (default 100).
    pub critic_ridge: Option<f64>,
    /// Initial critic weights (default `running-cost`).
    pub critic_init: Option<CriticInit>,
    /// A critic file (`mpcrl critic fit`) with the initial weights; overrides `critic_init` and
    /// `critic_features`.
    pub critic: Option<String>,
    /// Wall-time limit of each actor solve [s] (default none): the backend returns its best
    /// iterate with status `deadline` when it is reached.
    pub deadline: Option<f64>,
    /// Largest |ϑᵢ| a critic update may produce before it is rejected (default 1e6).
    pub critic_max_weight: Option<f64>,
    /// Faults injected into the backend's results (testing the runner).
    pub faults: Option<Faults>,
}

impl RawEpisode {
    /// Reads a TOML file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Io {
            path: p.clone(),
            source,
        })?;
        toml::from_str(&text).map_err(|e| InputError::Syntax {
            path: p,
            msg: e.to_string(),
        })
    }

    /// Fields set in `over` replace those of `self`.
    pub fn overlay(self, over: RawEpisode) -> RawEpisode {
        macro_rules! pick {
            ($($f:ident),*) => { RawEpisode { $($f: over.$f.or(self.$f)),* } };
        }
        pick!(
            controller,
            backend,
            horizon_steps,
            horizon,
            dt,
            pred_step,
            weights,
            gamma,
            start,
            goal,
            duration,
            profile,
            seed,
            noise_std,
            actuator_lag,
            critic_buffer,
            critic_features,
            critic_period,
            critic_ridge,
            deadline,
            critic_max_weight,
            faults,
            critic_init,
            critic
        )
    }

    /// Applies defaults and validates; `origin` names the source in errors.
    pub fn validate(self, origin: &str) -> Result<EpisodeConfig, InputError> {
        let err = |f: &str, m: String| InputError::field(origin, f, m);
        let controller = self
            .controller
            .ok_or_else(|| err("controller", "missing".into()))?;
        let backend = self
            .backend
            .ok_or_else(|| err("backend", "missing".into()))?;
        let dt = problem::positive(origin, "dt", Some(self.dt.unwrap_or(0.1)))?;
        let pred_step = problem::positive(origin, "pred_step", Some(self.pred_step.unwrap_or(dt)))?;
        let horizon_steps =
            problem::horizon_steps(origin, self.horizon_steps, self.horizon, pred_step)?;
        let weights = problem::weights(
            origin,
            "weights",
            Some(
                self.weights
                    .as_deref()
                    .unwrap_or(&[1.0, 10.0, 1.0, 0.0, 0.0]),
            ),
        )?;
        let gamma = self.gamma.unwrap_or(1.0);
        if !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0) {
            return Err(err("gamma", format!("must lie in (0, 1], got {gamma}")));
        }
        let start = problem::pose(
            origin,
            "start",
            Some(self.start.as_deref().unwrap_or(&[-2.0, -2.0, 0.0])),
        )?;
        let goal = problem::pose(
            origin,
            "goal",
            Some(self.goal.as_deref().unwrap_or(&[0.0; 3])),
        )?;
        let duration = problem::positive(origin, "duration", Some(self.duration.unwrap_or(20.0)))?;
        let steps = (duration / dt).round();
        if !(1.0..=1e8).contains(&steps) {
            return Err(err(
                "duration",
                format!("{duration} s at dt {dt} s gives {steps} steps (1 to 1e8 allowed)"),
            ));
        }
        let noise = self.noise_std.unwrap_or_else(|| vec![0.0, 0.0]);
        if noise.len() != 2 || noise.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(err(
                "noise_std",
                format!("expected two finite numbers ≥ 0 [m, rad], got {noise:?}"),
            ));
        }
        let actuator_lag = self.actuator_lag.unwrap_or(0.0);
        if !(actuator_lag.is_finite() && actuator_lag >= 0.0) {
            return Err(err(
                "actuator_lag",
                format!("must be a finite number ≥ 0, got {actuator_lag}"),
            ));
        }
        let critic_buffer = self.critic_buffer.unwrap_or(10);
        if !(2..=100_000).contains(&critic_buffer) {
            return Err(err(
                "critic_buffer",
                format!("must lie in 2 ..= 100000, got {critic_buffer}"),
            ));
        }
        let critic_period = self.critic_period.unwrap_or(1);
        if critic_period == 0 {
            return Err(err("critic_period", "must be at least 1".into()));
        }
        let critic_file = match &self.critic {
            Some(path) => Some(
                crate::replay::load_critic(Path::new(path))
                    .map_err(|e| InputError::field(origin, "critic", e.to_string()))?,
            ),
            None => None,
        };
        let deadline_s = match self.deadline {
            None => None,
            Some(d) => Some(problem::positive(origin, "deadline", Some(d))?),
        };
        let critic_max_weight = problem::positive(
            origin,
            "critic_max_weight",
            Some(self.critic_max_weight.unwrap_or(1e6)),
        )?;
        if let Some(f) = &self.faults {
            if !(f.slow_s.is_finite() && f.slow_s >= 0.0 && f.slow_s <= 60.0) {
                return Err(err(
                    "faults.slow_s",
                    format!("must lie in [0, 60], got {}", f.slow_s),
                ));
            }
        }
        let critic_ridge = problem::positive(
            origin,
            "critic_ridge",
            Some(self.critic_ridge.unwrap_or(100.0)),
        )?;
        Ok(EpisodeConfig {
            controller,
            backend,
            horizon_steps,
            dt,
            pred_step,
            weights,
            gamma,
            start,
            goal,
            duration,
            steps: steps as usize,
            profile: self.profile.unwrap_or(Profile::Paper),
            seed: self.seed.unwrap_or(0),
            noise_std: [noise[0], noise[1]],
            actuator_lag,
            critic_buffer,
            critic_features: critic_file
                .as_ref()
                .map(|c| c.features)
                .or(self.critic_features)
                .unwrap_or(Features::Quadratic),
            critic_period,
            critic_ridge,
            critic_init: self.critic_init.unwrap_or(CriticInit::RunningCost),
            critic_file: self.critic.clone(),
            critic_initial: critic_file,
            backend_settings: None,
            deadline_s,
            critic_max_weight,
            faults: self.faults.clone().filter(Faults::any),
        })
    }
}

/// Validated episode settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeConfig {
    /// Controller.
    pub controller: Controller,
    /// Backend.
    pub backend: BackendKind,
    /// Number of actions N.
    pub horizon_steps: usize,
    /// Control period δ [s].
    pub dt: f64,
    /// Euler prediction step h [s].
    pub pred_step: f64,
    /// diag R over [x, y, θ, v, ω].
    pub weights: [f64; CHI],
    /// Discount factor γ.
    pub gamma: f64,
    /// Start pose, world frame.
    pub start: Pose,
    /// Goal pose, world frame.
    pub goal: Pose,
    /// Episode length [s].
    pub duration: f64,
    /// Control steps (duration / dt).
    pub steps: usize,
    /// Robot limit profile.
    pub profile: Profile,
    /// Noise seed.
    pub seed: u64,
    /// Measurement noise standard deviations [m, rad].
    pub noise_std: [f64; 2],
    /// Actuator time constant [s].
    pub actuator_lag: f64,
    /// Critic replay buffer size M.
    pub critic_buffer: usize,
    /// Critic features.
    pub critic_features: Features,
    /// Critic update period [steps].
    pub critic_period: usize,
    /// Ridge toward the previous critic weights.
    pub critic_ridge: f64,
    /// Initial critic weights.
    pub critic_init: CriticInit,
    /// The critic file the initial weights came from, if any.
    pub critic_file: Option<String>,
    /// Initial weights from `critic_file` (overrides `critic_init`).
    pub critic_initial: Option<Critic>,
    /// Backend settings (None: the backend's defaults).
    #[serde(default)]
    pub backend_settings: Option<BackendSettings>,
    /// Wall-time limit of each actor solve [s].
    #[serde(default)]
    pub deadline_s: Option<f64>,
    /// Largest accepted |ϑᵢ| of a critic update.
    #[serde(default = "default_max_weight")]
    pub critic_max_weight: f64,
    /// Injected faults.
    #[serde(default)]
    pub faults: Option<Faults>,
}

fn default_max_weight() -> f64 {
    1e6
}

/// One control step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Time [s].
    pub t: f64,
    /// True state in the goal frame.
    pub state: Pose,
    /// Applied action [v, ω].
    pub action: [f64; 2],
    /// ρ(state, action).
    pub stage_cost: f64,
    /// Actor objective at the returned actions.
    pub objective: f64,
    /// Wall time of the actor solve [s].
    pub solve_time_s: f64,
    /// Solve status label.
    pub status: String,
    /// Solver iterations.
    pub iterations: u64,
    /// Whether the solver's action was replaced by the fallback.
    pub fallback: bool,
    /// RMS TD residual of the critic update at this step (RQL/SQL, when one was accepted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub td_rms: Option<f64>,
}

/// The critic at the end of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CriticSummary {
    /// Features.
    pub features: Features,
    /// Final weights.
    pub theta: Vec<f64>,
    /// Accepted updates.
    pub updates: u64,
    /// Rejected updates.
    pub rejected: u64,
    /// RMS TD residual of the last accepted update.
    pub td_rms_last: Option<f64>,
}

/// The result of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Settings.
    pub config: EpisodeConfig,
    /// How the backend honoured the bounds.
    pub bounds_handling: String,
    /// Σₖ ρ(xₖ, uₖ)·dt over the applied steps (true state, goal frame).
    pub accumulated_cost: f64,
    /// Final true state in the goal frame.
    pub final_state: Pose,
    /// Distance to the goal at the end [m].
    pub final_distance: f64,
    /// |heading error| at the end [rad].
    pub final_heading_error: f64,
    /// Control steps run.
    pub steps: usize,
    /// Actor solve times [s].
    pub latency_s: Latency,
    /// Solve statuses and their counts.
    pub status_counts: BTreeMap<String, u64>,
    /// Steps where the fallback action was applied.
    pub fallbacks: u64,
    /// Critic summary (RQL and SQL).
    pub critic: Option<CriticSummary>,
    /// Per-step records.
    pub records: Vec<StepRecord>,
}

/// Runs an episode on the model plant described by `cfg`.
pub fn run(cfg: &EpisodeConfig) -> Result<EpisodeResult, InputError> {
    let mut plant = ModelPlant::new(cfg.start, cfg.noise_std, cfg.actuator_lag, cfg.seed);
    run_on(cfg, &mut plant)
}

/// Runs an episode of `cfg` on any plant, keeping every step in the result.
pub fn run_on(cfg: &EpisodeConfig, plant: &mut dyn Plant) -> Result<EpisodeResult, InputError> {
    run_inner(cfg, plant, None)
}

/// A consumer of streamed step records.
pub type RecordSink<'a> = &'a mut dyn FnMut(&StepRecord) -> std::io::Result<()>;

/// Runs an episode on the model plant, handing every step to `sink` instead of keeping it: memory
/// stays the same however long the episode (latency percentiles then come from a fixed-size
/// log histogram, within 1.2 %; the maximum is exact). `records` of the result is empty.
pub fn run_streaming(
    cfg: &EpisodeConfig,
    sink: RecordSink<'_>,
) -> Result<EpisodeResult, InputError> {
    let mut plant = ModelPlant::new(cfg.start, cfg.noise_std, cfg.actuator_lag, cfg.seed);
    run_inner(cfg, &mut plant, Some(sink))
}

fn run_inner(
    cfg: &EpisodeConfig,
    plant: &mut dyn Plant,
    mut sink: Option<RecordSink<'_>>,
) -> Result<EpisodeResult, InputError> {
    let streaming = sink.is_some();
    let limits = cfg.profile.limits();
    let n = cfg.horizon_steps;
    let mut critic = cfg.controller.uses_critic().then(|| {
        let f = cfg.critic_features;
        let theta = match (&cfg.critic_initial, cfg.critic_init) {
            (Some(c), _) => c.theta.clone(),
            (None, CriticInit::RunningCost) => f.weights_of_running_cost(&cfg.weights),
            (None, CriticInit::Zeros) => vec![0.0; f.len()],
        };
        TdCritic::new(
            TdSettings {
                features: f,
                buffer: cfg.critic_buffer,
                gamma: cfg.gamma,
                ridge: cfg.critic_ridge,
                max_weight: cfg.critic_max_weight,
            },
            cfg.weights,
            theta,
        )
    });
    let spec = ActorSpec {
        controller: cfg.controller,
        horizon_steps: n,
        pred_step: cfg.pred_step,
        weights: cfg.weights,
        gamma: cfg.gamma,
        limits,
        critic: critic.as_ref().map(|c| Critic {
            features: cfg.critic_features,
            theta: c.theta().to_vec(),
        }),
    };
    let mut problem = ActorProblem::new(spec, to_goal_frame(plant.pose(), cfg.goal));
    let settings = match &cfg.backend_settings {
        Some(s) if s.kind() == cfg.backend => s.clone(),
        _ => BackendSettings::default_for(cfg.backend),
    };
    let mut backend = make_backend(&settings)
        .map_err(|e| InputError::field("episode", "backend", e.to_string()))?;
    if let Some(f) = cfg.faults.clone() {
        backend = Box::new(FaultInjector::new(backend, f));
    }
    backend.set_time_limit(cfg.deadline_s.map(std::time::Duration::from_secs_f64));
    let mut prev = vec![0.0; 2 * n];
    let mut warm = vec![0.0; 2 * n];
    let mut sol = vec![0.0; 2 * n];
    let mut records = Vec::with_capacity(if streaming { 0 } else { cfg.steps });
    let mut times = Vec::with_capacity(if streaming { 0 } else { cfg.steps });
    let mut sketch = crate::stats::LatencySketch::default();
    let mut status_counts = BTreeMap::new();
    let (mut fallbacks, mut acc) = (0u64, 0.0);
    for k in 0..cfg.steps {
        let truth = to_goal_frame(plant.pose(), cfg.goal);
        let seen = to_goal_frame(plant.observe(), cfg.goal);
        let mut td_rms = None;
        if let Some(c) = critic.as_mut() {
            if k > 0 && k % cfg.critic_period == 0 && c.update() {
                problem.set_critic_weights(c.theta());
                td_rms = Some(c.last_td_rms());
            }
        }
        problem.set_state(seen);
        shift_warm_start(&prev, &mut warm);
        let t0 = Instant::now();
        let outcome = backend.solve(&problem, &warm, &mut sol);
        let elapsed = t0.elapsed().as_secs_f64();
        if streaming {
            sketch.add(elapsed);
        } else {
            times.push(elapsed);
        }
        let (status, objective, iterations) = match &outcome {
            Ok(st) => (st.status.label().to_string(), st.objective, st.iterations),
            Err(e) => (format!("error: {e}"), f64::NAN, 0),
        };
        *status_counts.entry(status.clone()).or_insert(0) += 1;
        let proposed = [sol[0], sol[1]];
        // never sent to the plant: a failed, non-finite or out-of-bounds solution
        let failed = !matches!(&outcome, Ok(st) if !matches!(st.status, SolveStatus::Failed(_)));
        let usable = !failed && limits.admits(proposed) && sol.iter().all(|v| v.is_finite());
        let action = if usable {
            prev.copy_from_slice(&sol);
            proposed
        } else {
            fallbacks += 1;
            let a = limits.saturate([warm[0], warm[1]]);
            prev.copy_from_slice(&warm);
            a
        };
        let stage_cost = running_cost(&cfg.weights, &chi(truth, action));
        acc += stage_cost * cfg.dt;
        if let Some(c) = critic.as_mut() {
            c.push(chi(seen, action));
        }
        plant.apply(action, cfg.dt);
        let record = StepRecord {
            t: k as f64 * cfg.dt,
            state: truth,
            action,
            stage_cost,
            objective,
            solve_time_s: elapsed,
            status,
            iterations,
            fallback: !usable,
            td_rms,
        };
        match sink.as_mut() {
            Some(f) => f(&record).map_err(|source| InputError::Io {
                path: "step records".into(),
                source,
            })?,
            None => records.push(record),
        }
    }
    let final_state = to_goal_frame(plant.pose(), cfg.goal);
    Ok(EpisodeResult {
        config: cfg.clone(),
        bounds_handling: backend.bounds_handling().to_string(),
        accumulated_cost: acc,
        final_state,
        final_distance: final_state[0].hypot(final_state[1]),
        final_heading_error: final_state[2].abs(),
        steps: cfg.steps,
        latency_s: if streaming {
            sketch.latency()
        } else {
            Latency::of(&times)
        },
        status_counts,
        fallbacks,
        critic: critic.map(|c| CriticSummary {
            features: cfg.critic_features,
            theta: c.theta().to_vec(),
            updates: c.updates(),
            rejected: c.rejected(),
            td_rms_last: c.last_td_rms().is_finite().then(|| c.last_td_rms()),
        }),
        records,
    })
}
