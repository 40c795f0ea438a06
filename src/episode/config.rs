//! Episode settings: as written (TOML file or command line) and validated.

use std::path::Path;

use mpcrl_solvers::{BackendKind, BackendSettings, Faults};
use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::cost::{Critic, Features, CHI};
use crate::input::InputError;
use crate::model::{Pose, Profile};
use crate::problem;

/// Where the critic's weights start.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum CriticInit {
    /// Q̂ = ρ: the running cost written in the critic's features.
    RunningCost,
    /// All weights zero.
    Zeros,
    /// All weights one (rcognita's initial guess).
    Ones,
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
    /// A calibrated actuator (delay, lags and gains of v and ω) in place of `actuator_lag`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<crate::plant::Actuator>,
    /// Critic replay buffer size M (default 10).
    pub critic_buffer: Option<usize>,
    /// Critic features (default `quadratic`).
    pub critic_features: Option<Features>,
    /// Critic update period in control steps (default 1).
    pub critic_period: Option<usize>,
    /// Ridge toward the previous critic weights (default 100).
    pub critic_ridge: Option<f64>,
    /// Fit the critic's weights inside the box [lo, hi] instead of the ridge (rcognita: [0, 1000]).
    pub critic_bounds: Option<Vec<f64>>,
    /// Initial critic weights (default `running-cost`).
    pub critic_init: Option<CriticInit>,
    /// A critic file (`mpcrl critic fit`) with the initial weights; overrides `critic_init`, and
    /// sets `critic_features` (given as well, they must agree).
    pub critic: Option<String>,
    /// Wall-time limit of each actor solve [s] (default none): the backend returns its best
    /// iterate with status `deadline` when it is reached.
    pub deadline: Option<f64>,
    /// Largest |ϑᵢ| a critic update may produce before it is rejected (default 1e6).
    pub critic_max_weight: Option<f64>,
    /// Faults injected into the backend's results (testing the runner).
    pub faults: Option<Faults>,
    /// The harness's relative stationarity tolerance of verification (default 1e-6).
    pub stationarity_tol: Option<f64>,
    /// A critic that never updates (default false): its initial weights throughout, for
    /// baselines that separate learning from structure.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_frozen: Option<bool>,
    /// A factor on the initial critic weights (default 1): with `critic_frozen`, RQL's terminal
    /// Q̂ = κ·ρ is MPC with a terminal cost κ·ρ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_init_scale: Option<f64>,
    /// Which action a critic sample pairs with its state (default `applied`; rcognita's
    /// `previous-action`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_pairing: Option<crate::critic::CriticPairing>,
}

impl RawEpisode {
    /// Reads a TOML file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let p = path.display().to_string();
        let text = crate::input::read_text(path)?;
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
            plant,
            critic_buffer,
            critic_features,
            critic_period,
            critic_ridge,
            critic_bounds,
            deadline,
            critic_max_weight,
            faults,
            critic_init,
            critic,
            stationarity_tol,
            critic_frozen,
            critic_init_scale,
            critic_pairing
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
        let (dt, pred_step, horizon_steps) = self.step_fields(origin)?;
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
        let (start, goal, duration, steps) = self.course_fields(origin, dt)?;
        let (noise, actuator_lag) = self.plant_fields(origin)?;
        let c = self.critic_fields(origin)?;
        let deadline_s = self.deadline_and_faults(origin)?;
        let stationarity_tol = crate::solvers::stationarity::check_tol(
            self.stationarity_tol
                .unwrap_or(crate::runner::DEFAULT_STATIONARITY_TOL),
        )
        .map_err(|e| InputError::field(origin, "stationarity_tol", e))?;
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
            plant: self.plant,
            critic_buffer: c.critic_buffer,
            critic_features: c
                .file
                .as_ref()
                .map(|c| c.features)
                .or(self.critic_features)
                .unwrap_or(Features::Quadratic),
            critic_period: c.critic_period,
            critic_ridge: c.critic_ridge,
            critic_bounds: c.critic_bounds,
            critic_init: self.critic_init.unwrap_or(CriticInit::RunningCost),
            critic_file: self.critic.clone(),
            critic_initial: c.file,
            backend_settings: None,
            deadline_s,
            critic_max_weight: c.critic_max_weight,
            faults: self.faults.clone().filter(Faults::any),
            stationarity_tol,
            critic_frozen: self.critic_frozen.unwrap_or(false),
            critic_init_scale: c.critic_init_scale,
            critic_pairing: self.critic_pairing.unwrap_or_default(),
            deadline_fallback: false,
        })
    }

    /// The step fields: the control period, the prediction step and the horizon in actions.
    fn step_fields(&self, origin: &str) -> Result<(f64, f64, usize), InputError> {
        let dt = crate::input::positive(origin, "dt", Some(self.dt.unwrap_or(0.1)))?;
        let pred_step =
            crate::input::positive(origin, "pred_step", Some(self.pred_step.unwrap_or(dt)))?;
        let horizon_steps =
            problem::horizon_steps(origin, self.horizon_steps, self.horizon, pred_step)?;
        Ok((dt, pred_step, horizon_steps))
    }

    /// The course's fields: start, goal, duration, and its (rounded) steps at the period `dt`.
    fn course_fields(&self, origin: &str, dt: f64) -> Result<(Pose, Pose, f64, f64), InputError> {
        let err = |f: &str, m: String| InputError::field(origin, f, m);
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
        let duration =
            crate::input::positive(origin, "duration", Some(self.duration.unwrap_or(20.0)))?;
        let steps = (duration / dt).round();
        if !(1.0..=1e8).contains(&steps) {
            return Err(err(
                "duration",
                format!("{duration} s at dt {dt} s gives {steps} steps (1 to 1e8 allowed)"),
            ));
        }
        Ok((start, goal, duration, steps))
    }

    /// The plant's fields: the measurement noise, and the default plant's lag or a `[plant]`.
    fn plant_fields(&self, origin: &str) -> Result<(Vec<f64>, f64), InputError> {
        let err = |f: &str, m: String| InputError::field(origin, f, m);
        let noise = self.noise_std.clone().unwrap_or_else(|| vec![0.0, 0.0]);
        if noise.len() != 2
            || noise
                .iter()
                .any(|v| !crate::input::in_range(*v) || *v < 0.0)
        {
            return Err(err(
                "noise_std",
                format!("expected two finite numbers in [0, 1e12] [m, rad], got {noise:?}"),
            ));
        }
        let actuator_lag = self.actuator_lag.unwrap_or(0.0);
        if !(crate::input::in_range(actuator_lag) && actuator_lag >= 0.0) {
            return Err(err(
                "actuator_lag",
                format!("must be a finite number in [0, 1e12], got {actuator_lag:e}"),
            ));
        }
        if let Some(a) = &self.plant {
            if actuator_lag != 0.0 {
                return Err(err(
                    "actuator_lag",
                    "a [plant] names the lags (plant.lag_s): give one or the other".into(),
                ));
            }
            a.check().map_err(|(f, m)| err(&format!("plant.{f}"), m))?;
        }
        Ok((noise, actuator_lag))
    }

    /// The per-solve deadline and the fault injector's settings.
    fn deadline_and_faults(&self, origin: &str) -> Result<Option<f64>, InputError> {
        let err = |f: &str, m: String| InputError::field(origin, f, m);
        let deadline_s = match self.deadline {
            None => None,
            Some(d) => {
                let d = crate::input::positive(origin, "deadline", Some(d))?;
                // a solve's time limit: at most a day, so that it is a valid duration
                if d > 86_400.0 {
                    return Err(err("deadline", format!("must be at most 86400 s, got {d}")));
                }
                Some(d)
            }
        };
        if let Some(f) = &self.faults {
            if !(f.slow_s.is_finite() && f.slow_s >= 0.0 && f.slow_s <= 60.0) {
                return Err(err(
                    "faults.slow_s",
                    format!("must lie in [0, 60], got {}", f.slow_s),
                ));
            }
        }
        Ok(deadline_s)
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
    /// A calibrated actuator in place of `actuator_lag` ([`EpisodeConfig::actuator`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<crate::plant::Actuator>,
    /// Critic replay buffer size M.
    pub critic_buffer: usize,
    /// Critic features.
    pub critic_features: Features,
    /// Critic update period [steps].
    pub critic_period: usize,
    /// Ridge toward the previous critic weights.
    pub critic_ridge: f64,
    /// The box of the critic's weights, when they are fitted inside one instead of the ridge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_bounds: Option<[f64; 2]>,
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
    /// The harness's relative stationarity tolerance of verification.
    #[serde(default = "default_tol")]
    pub stationarity_tol: f64,
    /// The critic never updates (its initial weights throughout).
    #[serde(default, skip_serializing_if = "is_false")]
    pub critic_frozen: bool,
    /// The factor on the initial critic weights.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub critic_init_scale: f64,
    /// Which action a critic sample pairs with its state.
    #[serde(
        default,
        skip_serializing_if = "crate::critic::CriticPairing::is_applied"
    )]
    pub critic_pairing: crate::critic::CriticPairing,
    /// A solve stopped by the deadline sends the shifted previous plan's next action
    /// (`mpcrl drive` on a live robot).
    #[serde(default, skip_serializing_if = "is_false")]
    pub deadline_fallback: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn one() -> f64 {
    1.0
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

impl EpisodeConfig {
    /// The actuator of the model plant: the calibrated one when given, else `actuator_lag` for
    /// both velocities.
    pub fn actuator(&self) -> crate::plant::Actuator {
        self.plant
            .unwrap_or_else(|| crate::plant::Actuator::lag(self.actuator_lag))
    }

    /// The actor specification of these settings with `critic` (RQL/SQL; None: Q̂ = ρ).
    pub fn actor_spec(&self, critic: Option<Critic>) -> crate::actor::ActorSpec {
        crate::runner::actor_spec(
            self.controller,
            self.horizon_steps,
            self.pred_step,
            self.weights,
            self.gamma,
            self.profile,
            critic,
        )
    }
}

fn default_tol() -> f64 {
    crate::runner::DEFAULT_STATIONARITY_TOL
}

fn default_max_weight() -> f64 {
    1e6
}
