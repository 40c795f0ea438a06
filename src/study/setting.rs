//! One setting of a study: a combination of the axes (or an extra, or a critic search's
//! candidate applied to the primary setting), its file-name id and what differs from the base.

use serde::{Deserialize, Serialize};

use super::CriticSolve;
use crate::cost::Features;
use crate::critic::CriticPairing;

/// One combination of the axes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    /// Critic features.
    pub critic_features: Features,
    /// TD solve.
    pub critic_solve: CriticSolve,
    /// Buffer size M.
    pub critic_buffer: usize,
    /// Action weight of R.
    pub action_weight: f64,
    /// Episode length [s].
    pub duration: f64,
    /// Prediction step [s].
    pub pred_step: f64,
    /// Horizon [s].
    pub horizon: f64,
    /// The control period [s] when it is not the base experiment's (an extra setting's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Which action a critic sample pairs with its state (the critic search's rcognita pairing;
    /// default `applied`).
    #[serde(default, skip_serializing_if = "CriticPairing::is_applied")]
    pub critic_pairing: CriticPairing,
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

impl Setting {
    /// A file-name-safe id, e.g. `f15-ridge100-m10-a0-t20-h0.1-H1.2`.
    pub fn id(&self) -> String {
        let f = self.critic_features.len();
        let solve = match self.critic_solve {
            CriticSolve::Ridge(l) => format!("ridge{l}"),
            CriticSolve::Bounded => "bounded".into(),
        };
        let dt = self.dt.map_or(String::new(), |d| format!("-d{d}"));
        let pair = match self.critic_pairing {
            CriticPairing::Applied => "",
            CriticPairing::PreviousAction => "-prev",
        };
        format!(
            "f{f}-{solve}-m{}{pair}-a{}-t{}-h{}-H{}{dt}",
            self.critic_buffer, self.action_weight, self.duration, self.pred_step, self.horizon
        )
    }

    /// What differs from `base`, in words ("base" when nothing does).
    pub fn change_from(&self, base: &Setting) -> String {
        let mut d = Vec::new();
        if self.critic_features != base.critic_features {
            d.push(format!("{} features", self.critic_features.len()));
        }
        if self.critic_solve != base.critic_solve {
            d.push(self.critic_solve.label());
        }
        if self.critic_buffer != base.critic_buffer {
            d.push(format!("M = {}", self.critic_buffer));
        }
        if self.critic_pairing != base.critic_pairing {
            d.push("previous-action pairing".into());
        }
        if self.action_weight != base.action_weight {
            d.push(format!("action weights {}", self.action_weight));
        }
        if self.duration != base.duration {
            d.push(format!("{} s episodes", self.duration));
        }
        if self.pred_step != base.pred_step {
            d.push(format!("h = {} s", self.pred_step));
        }
        if self.horizon != base.horizon {
            d.push(format!("horizon {} s", self.horizon));
        }
        if self.dt != base.dt {
            if let Some(dt) = self.dt {
                d.push(format!("δ = {dt} s"));
            }
        }
        if d.is_empty() {
            "base".into()
        } else {
            d.join(", ")
        }
    }
}
