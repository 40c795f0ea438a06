//! The study file (`experiments/sensitivity.toml`): the base experiment, the backend, the values
//! of each axis and which combinations of them run, the thresholds of the verdicts and the extra
//! settings; its checks, and the primary analysis it names. The primary analysis's form is
//! [`primary`] (its baselines: [`baselines`], its critic search: [`search`]); the settings the
//! design expands to and their experiments are [`crate::study`]'s.

pub mod baselines;
pub mod primary;
pub mod search;

use serde::{Deserialize, Serialize};

use crate::cost::Features;
use crate::input::InputError;

/// How the TD problem of the critic is solved.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CriticSolve {
    /// A ridge of λ toward the previous weights (`{ ridge = 100.0 }`).
    Ridge(f64),
    /// Weights bounded to [0, 1000], rcognita's (`"bounded"`).
    Bounded,
}

impl CriticSolve {
    /// The solve's name in a setting's label (its change from the base setting).
    pub(crate) fn label(self) -> String {
        match self {
            CriticSolve::Ridge(l) => format!("ridge {l}"),
            CriticSolve::Bounded => "bounded [0, 1000]".into(),
        }
    }
}

/// The values tried per axis; the first of each is the base.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// Critic features.
    pub critic_features: Vec<Features>,
    /// TD solve.
    pub critic_solve: Vec<CriticSolve>,
    /// Buffer size M.
    pub critic_buffer: Vec<usize>,
    /// The weight of v² and of ω² in R (0: R only semi-definite).
    pub action_weight: Vec<f64>,
    /// Episode length [s].
    pub duration: Vec<f64>,
    /// Prediction step h [s] (a multiple of the control period).
    pub pred_step: Vec<f64>,
    /// Horizon [s].
    pub horizon: Vec<f64>,
}

/// Which combinations of the axes run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Design {
    /// The base, then each axis's other values with the rest at the base.
    OneAtATime,
    /// Every combination.
    Full,
}

/// A study file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// The experiment file the settings vary (`paper`: the embedded experiments/paper.toml).
    pub base: String,
    /// The backend every setting runs on.
    pub backend: mpcrl_solvers::BackendKind,
    /// Seeded runs per start (replaces the base's).
    pub runs: usize,
    /// The design.
    pub design: Design,
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// Seed of the bootstrap.
    pub bootstrap_seed: u64,
    /// The axes.
    pub axes: Axes,
    /// The start poses of every setting (replacing the base experiment's); absent: the base's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<Vec<Vec<f64>>>,
    /// Where the starts come from, in words (shown with the claims).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts_note: Option<String>,
    /// The thresholds of the verdicts.
    #[serde(default)]
    pub thresholds: Thresholds,
    /// Settings beyond the design, each the base with another horizon, prediction step and
    /// control period.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra: Vec<Extra>,
    /// The pre-registered primary analysis: a file's path (absent: the embedded
    /// experiments/claims.toml).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub primary: Option<String>,
}

/// The thresholds of a study's verdicts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thresholds {
    /// Level of every interval and of Holm's correction (0.05: 95 % intervals).
    pub alpha: f64,
    /// The least share of a setting's solves the harness verified for its verdicts to count;
    /// a setting below it is listed as unreliable.
    pub min_verified: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds {
            alpha: 0.05,
            min_verified: 0.99,
        }
    }
}

/// A setting beyond the design: the base with its horizon, prediction step and, if given,
/// control period replaced (the short horizon at finer steps, where an N of 2 cannot
/// stabilise).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extra {
    /// Horizon [s].
    pub horizon: f64,
    /// Prediction step h [s].
    pub pred_step: f64,
    /// Control period δ [s] (default: the base experiment's); h must be a multiple of it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
}

/// The most settings a study's design may have.
pub const MAX_SETTINGS: usize = 10_000;

impl StudyConfig {
    /// Parses and checks a study file; `origin` names it in errors.
    pub fn parse(origin: &str, text: &str) -> Result<Self, InputError> {
        let c: StudyConfig = toml::from_str(text).map_err(|e| InputError::Syntax {
            path: origin.to_string(),
            msg: e.to_string(),
        })?;
        let err = |f: &str, m: String| Err(InputError::field(origin, f, m));
        let a = &c.axes;
        for (name, n) in [
            ("axes.critic_features", a.critic_features.len()),
            ("axes.critic_solve", a.critic_solve.len()),
            ("axes.critic_buffer", a.critic_buffer.len()),
            ("axes.action_weight", a.action_weight.len()),
            ("axes.duration", a.duration.len()),
            ("axes.pred_step", a.pred_step.len()),
            ("axes.horizon", a.horizon.len()),
        ] {
            if n == 0 {
                return err(name, "must list at least one value (the base)".into());
            }
        }
        if a.action_weight
            .iter()
            .any(|w| !(w.is_finite() && *w >= 0.0))
        {
            return err("axes.action_weight", "must be finite and ≥ 0".into());
        }
        if let Some(CriticSolve::Ridge(l)) = a
            .critic_solve
            .iter()
            .find(|s| matches!(s, CriticSolve::Ridge(l) if !(l.is_finite() && *l > 0.0)))
        {
            return err("axes.critic_solve", format!("a ridge must be > 0, got {l}"));
        }
        if c.runs == 0 || c.runs > 1000 {
            return err("runs", format!("must lie in 1 ..= 1000, got {}", c.runs));
        }
        if !(100..=1_000_000).contains(&c.bootstrap) {
            return err(
                "bootstrap",
                format!("must lie in 100 ..= 1000000, got {}", c.bootstrap),
            );
        }
        let t = &c.thresholds;
        if !(t.alpha > 0.0 && t.alpha < 0.5) {
            return err(
                "thresholds.alpha",
                format!("must lie in (0, 0.5), got {}", t.alpha),
            );
        }
        if !(0.0..=1.0).contains(&t.min_verified) {
            return err(
                "thresholds.min_verified",
                format!("must lie in [0, 1], got {}", t.min_verified),
            );
        }
        if c.starts.as_ref().is_some_and(|s| s.is_empty()) {
            return err("starts", "must list at least one start".into());
        }
        for (i, x) in c.extra.iter().enumerate() {
            let ok = |v: f64| v.is_finite() && v > 0.0 && v <= 1e4;
            if !(ok(x.horizon) && ok(x.pred_step) && x.dt.is_none_or(ok)) {
                return Err(InputError::field(
                    origin,
                    format!("extra[{i}]"),
                    "horizon, pred_step and dt must be finite numbers in (0, 1e4] s",
                ));
            }
        }
        c.check_size(origin)?;
        Ok(c)
    }

    /// The number of settings of the design, counted without listing them.
    pub fn size(&self) -> f64 {
        let a = &self.axes;
        let lens = [
            a.critic_features.len(),
            a.critic_solve.len(),
            a.critic_buffer.len(),
            a.action_weight.len(),
            a.duration.len(),
            a.pred_step.len(),
            a.horizon.len(),
        ];
        let design = match self.design {
            Design::Full => lens.iter().map(|&n| n as f64).product(),
            Design::OneAtATime => 1.0 + lens.iter().map(|&n| n as f64 - 1.0).sum::<f64>(),
        };
        design + self.extra.len() as f64
    }

    /// Refuses a design of more than [`MAX_SETTINGS`] settings (checked again when `--full`
    /// switches the design after parsing).
    pub fn check_size(&self, origin: &str) -> Result<(), InputError> {
        let n = self.size();
        if n > MAX_SETTINGS as f64 {
            return Err(InputError::field(
                origin,
                "axes",
                format!("the design has {n:.0} settings, above the limit of {MAX_SETTINGS}"),
            ));
        }
        Ok(())
    }

    /// The primary analysis the study makes: its file, or the embedded experiments/claims.toml.
    pub fn primary_config(&self) -> Result<primary::PrimaryConfig, InputError> {
        match &self.primary {
            None => primary::PrimaryConfig::parse("experiments/claims.toml", primary::CLAIMS_TOML),
            Some(p) => {
                let text = crate::input::read_text(std::path::Path::new(p))?;
                primary::PrimaryConfig::parse(p, &text)
            }
        }
    }
}
