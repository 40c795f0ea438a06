//! The problem-file form (`../shared/oracle/README.md`) and its validation.
//!
//! Every error names the file and the field. Files are JSON; `NaN` and `Infinity`, which JSON
//! cannot express but some writers emit, are read so that the error can name the field holding
//! them rather than a column.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::actor::{ActorProblem, ActorSpec, Controller};
use crate::cost::{Critic, Features, CHI};
use crate::input::{finite_list, positive, read_json, InputError};
use crate::model::{to_goal_frame, Limits, Pose, Profile};

/// A critic as written in a problem file (an unknown key is an error naming it).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCritic {
    /// `quadratic` or `quad-nomix`.
    pub features: Option<String>,
    /// Weights.
    pub theta: Option<Vec<f64>>,
}

/// A problem file as written, before validation (an unknown key, such as a misspelt one, is an
/// error naming it).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawProblem {
    /// `mpc`, `rql` or `sql`.
    pub controller: Option<String>,
    /// Current pose, world frame.
    pub state: Option<Vec<f64>>,
    /// Goal pose, world frame.
    pub goal: Option<Vec<f64>>,
    /// Number of actions N.
    pub horizon_steps: Option<f64>,
    /// Horizon in seconds (N = horizon / pred_step), instead of `horizon_steps`.
    pub horizon: Option<f64>,
    /// Euler prediction step [s].
    pub pred_step: Option<f64>,
    /// diag R over [x, y, θ, v, ω].
    pub weights: Option<Vec<f64>>,
    /// Discount factor (default 1).
    pub gamma: Option<f64>,
    /// Speed limit [m/s].
    pub v_max: Option<f64>,
    /// Turn-rate limit [rad/s].
    pub omega_max: Option<f64>,
    /// A named profile instead of `v_max` and `omega_max`.
    pub profile: Option<String>,
    /// Critic (RQL and SQL).
    pub critic: Option<RawCritic>,
}

/// A validated problem file.
#[derive(Clone, Debug, PartialEq)]
pub struct ProblemFile {
    /// Everything but the state.
    pub spec: ActorSpec,
    /// Current pose, world frame.
    pub state: Pose,
    /// Goal pose, world frame.
    pub goal: Pose,
}

impl ProblemFile {
    /// Reads and validates a problem file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let raw: RawProblem = read_json(path)?;
        Self::validate(&path.display().to_string(), raw)
    }

    /// Validates a raw problem; `origin` names the source in errors.
    pub fn validate(origin: &str, raw: RawProblem) -> Result<Self, InputError> {
        let err = |field: &str, msg: String| InputError::field(origin, field, msg);
        let controller: Controller = raw
            .controller
            .as_deref()
            .ok_or_else(|| err("controller", "missing".into()))?
            .parse()
            .map_err(|e| err("controller", e))?;
        let state = pose(origin, "state", raw.state.as_deref())?;
        let goal = pose(origin, "goal", raw.goal.as_deref())?;
        let pred_step = positive(origin, "pred_step", raw.pred_step)?;
        let horizon_steps = horizon_steps(origin, raw.horizon_steps, raw.horizon, pred_step)?;
        let weights = weights(origin, "weights", raw.weights.as_deref())?;
        let gamma = match raw.gamma {
            None => 1.0,
            Some(g) if g.is_finite() && g > 0.0 && g <= 1.0 => g,
            Some(g) => return Err(err("gamma", format!("must lie in (0, 1], got {g}"))),
        };
        let limits = match (raw.v_max, raw.omega_max, raw.profile.as_deref()) {
            (None, None, Some(p)) => p
                .parse::<Profile>()
                .map_err(|e| err("profile", e))?
                .limits(),
            (v, w, _) => Limits {
                v_max: positive(origin, "v_max", v)?,
                omega_max: positive(origin, "omega_max", w)?,
            },
        };
        let critic = if controller.uses_critic() {
            Some(critic(origin, raw.critic.as_ref())?)
        } else {
            None
        };
        Ok(ProblemFile {
            spec: ActorSpec {
                controller,
                horizon_steps,
                pred_step,
                weights,
                gamma,
                limits,
                critic,
            },
            state,
            goal,
        })
    }

    /// The actor problem at the file's state (expressed in the goal frame).
    pub fn problem(&self) -> ActorProblem {
        ActorProblem::new(self.spec.clone(), to_goal_frame(self.state, self.goal))
    }
}

/// Validates a pose `[x, y, θ]`.
pub fn pose(origin: &str, field: &str, v: Option<&[f64]>) -> Result<Pose, InputError> {
    let v = finite_list(origin, field, v, 3)?;
    Ok([v[0], v[1], v[2]])
}

/// Validates running-cost weights (5 finite numbers ≥ 0).
pub fn weights(origin: &str, field: &str, v: Option<&[f64]>) -> Result<[f64; CHI], InputError> {
    let v = finite_list(origin, field, v, CHI)?;
    if let Some(i) = v.iter().position(|x| *x < 0.0) {
        return Err(InputError::field(
            origin,
            format!("{field}[{i}]"),
            format!("must be ≥ 0, got {}", v[i]),
        ));
    }
    Ok([v[0], v[1], v[2], v[3], v[4]])
}

/// The longest horizon N a problem, episode, replay or bench may ask for: the dense SQP
/// workspace grows as N² (8 MB at this limit, 3.2 GB at N = 10⁴) and a solve as about N^2.3.
pub const MAX_HORIZON_STEPS: usize = 500;

/// Resolves `horizon_steps` or `horizon` (seconds) into N ≥ 1.
pub fn horizon_steps(
    origin: &str,
    steps: Option<f64>,
    seconds: Option<f64>,
    pred_step: f64,
) -> Result<usize, InputError> {
    const MAX: f64 = MAX_HORIZON_STEPS as f64;
    let from_steps = match steps {
        None => None,
        Some(s) if s.is_finite() && s >= 1.0 && s.fract() == 0.0 && s <= MAX => Some(s as usize),
        Some(s) => {
            return Err(InputError::field(
                origin,
                "horizon_steps",
                format!("must be a whole number from 1 to {MAX}, got {s}"),
            ))
        }
    };
    let from_seconds = match seconds {
        None => None,
        Some(t) if t.is_finite() && t > 0.0 => {
            let n = (t / pred_step).round();
            if !(1.0..=MAX).contains(&n) || (n * pred_step - t).abs() > 1e-9 * t.max(1.0) {
                return Err(InputError::field(
                    origin,
                    "horizon",
                    format!("{t} s is not a whole number (1 to {MAX}) of pred_step {pred_step} s"),
                ));
            }
            Some(n as usize)
        }
        Some(t) => {
            return Err(InputError::field(
                origin,
                "horizon",
                format!("must be a finite number > 0, got {t}"),
            ))
        }
    };
    match (from_steps, from_seconds) {
        (Some(a), Some(b)) if a != b => Err(InputError::field(
            origin,
            "horizon",
            format!("{b} steps disagrees with horizon_steps {a}"),
        )),
        (Some(a), _) | (None, Some(a)) => Ok(a),
        (None, None) => Err(InputError::field(
            origin,
            "horizon_steps",
            "missing (give horizon_steps or horizon)",
        )),
    }
}

fn critic(origin: &str, raw: Option<&RawCritic>) -> Result<Critic, InputError> {
    let raw = raw.ok_or_else(|| {
        InputError::field(origin, "critic", "missing (rql and sql need a critic)")
    })?;
    let features: Features = raw
        .features
        .as_deref()
        .ok_or_else(|| InputError::field(origin, "critic.features", "missing"))?
        .parse()
        .map_err(|e: String| InputError::field(origin, "critic.features", e))?;
    let theta = finite_list(origin, "critic.theta", raw.theta.as_deref(), features.len())?;
    Ok(Critic { features, theta })
}

/// Reads an initial action sequence of `n` actions, flattened stage-major: `[[v, ω], …]` or
/// `{"actions": [[v, ω], …]}`; any other form is refused saying which forms are accepted.
pub fn load_init(path: &Path, n: usize) -> Result<Vec<f64>, InputError> {
    let p = path.display().to_string();
    let raw: serde_json::Value = read_json(path)?;
    let forms = "expected [[v, omega], …] or {\"actions\": [[v, omega], …]}";
    let list = match &raw {
        serde_json::Value::Array(v) => v,
        serde_json::Value::Object(m) => match m.get("actions") {
            Some(serde_json::Value::Array(v)) => v,
            Some(other) => {
                return Err(InputError::field(
                    &p,
                    "actions",
                    format!("{forms}; `actions` is {}", json_kind(other)),
                ))
            }
            None => {
                return Err(InputError::field(
                    &p,
                    "actions",
                    format!("{forms}; the object has no `actions`"),
                ))
            }
        },
        other => {
            return Err(InputError::field(
                &p,
                "actions",
                format!("{forms}, got {}", json_kind(other)),
            ))
        }
    };
    let mut pairs = Vec::with_capacity(list.len());
    for (k, a) in list.iter().enumerate() {
        let pair: Option<Vec<f64>> = a
            .as_array()
            .map(|v| {
                v.iter()
                    .map(serde_json::Value::as_f64)
                    .collect::<Option<Vec<f64>>>()
            })
            .unwrap_or(None);
        match pair {
            Some(v) => pairs.push(v),
            None => {
                return Err(InputError::field(
                    &p,
                    format!("actions[{k}]"),
                    format!("expected [v, omega] (two numbers), got {}", json_kind(a)),
                ))
            }
        }
    }
    if pairs.len() != n {
        return Err(InputError::field(
            &p,
            "actions",
            format!("expected {n} actions, got {}", pairs.len()),
        ));
    }
    let mut out = Vec::with_capacity(2 * n);
    for (k, a) in pairs.iter().enumerate() {
        if a.len() != 2 {
            return Err(InputError::field(
                &p,
                format!("actions[{k}]"),
                "expected [v, omega]",
            ));
        }
        if a.iter().any(|x| !x.is_finite()) {
            return Err(InputError::field(&p, format!("actions[{k}]"), "not finite"));
        }
        out.extend_from_slice(a);
    }
    Ok(out)
}

/// What a JSON value is, in words (for errors).
fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "a list that is not two numbers",
        serde_json::Value::Object(_) => "an object",
    }
}
