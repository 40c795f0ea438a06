//! `mpcrl study`: how the paper's claim depends on the settings the paper leaves open.
//!
//! A study file (`experiments/sensitivity.toml`) names a base experiment and, per axis, the values
//! to try: critic features (15 / 5), the TD solve (a ridge λ toward ϑ⁻, or weights bounded to a
//! box), the buffer size M, the action weights of R (0: semi-definite, or small and positive),
//! the episode length, the prediction step and the horizon. The first value of each axis is the
//! base. A *one-at-a-time* design (the default) varies one axis at a time from the base; a *full*
//! design runs every combination.
//!
//! Each setting is an experiment (MPC, RQL and SQL with an online critic, on one backend, from
//! the study's own set of starts), run by [`crate::experiment::run`] into `OUT/<setting id>/` —
//! resumable, and shardable with `--shard` like `mpcrl run`. A setting whose actions cannot
//! reach a costed state is *degenerate* ([`degenerate_reason`]): it is listed with its reason
//! and not run. A setting whose solves the harness verified below `thresholds.min_verified` is
//! *unreliable*: listed apart, in no verdict. Every other setting is tested on every claim of
//! the paper ([`crate::claims`]): two-level bootstrap intervals over starts and seeds, raw
//! verdicts, and Holm-corrected ones within each claim's family across the settings.
//!
//! The study file's form is [`crate::config::study`], what a study produces
//! [`crate::results::study`]; here are the settings its design expands to, each setting's
//! experiment, and the run.

pub mod baselines;
mod execute;
mod output;
pub mod primary;
mod run;
pub mod search;
mod variants;

pub use crate::claims::degenerate_reason;
pub use output::{markdown, write};
pub use run::{run, run_into, StudyOptions};

use crate::actor::Controller;
use crate::config::study::primary::PrimaryConfig;
use crate::config::study::{CriticSolve, Design, StudyConfig};
use crate::config::ExperimentConfig;
use crate::critic::CriticPairing;
use crate::results::study::Setting;

impl StudyConfig {
    /// The base setting (the first value of every axis).
    pub fn base_setting(&self) -> Setting {
        let a = &self.axes;
        Setting {
            critic_features: a.critic_features[0],
            critic_solve: a.critic_solve[0],
            critic_buffer: a.critic_buffer[0],
            action_weight: a.action_weight[0],
            duration: a.duration[0],
            pred_step: a.pred_step[0],
            horizon: a.horizon[0],
            dt: None,
            critic_pairing: CriticPairing::Applied,
        }
    }

    /// The settings the study runs: the design's, the base first, then the primary analysis's
    /// two settings unless the design has them.
    pub fn settings_with(&self, primary: &PrimaryConfig) -> Vec<Setting> {
        let mut out = self.settings();
        for s in primary.settings() {
            if !out.iter().any(|t| t.id() == s.id()) {
                out.push(s);
            }
        }
        out
    }

    /// The settings of the design, the base first.
    pub fn settings(&self) -> Vec<Setting> {
        let a = &self.axes;
        let base = self.base_setting();
        let mut out = vec![base];
        match self.design {
            Design::OneAtATime => {
                out.extend(a.critic_features[1..].iter().map(|&v| Setting {
                    critic_features: v,
                    ..base
                }));
                out.extend(a.critic_solve[1..].iter().map(|&v| Setting {
                    critic_solve: v,
                    ..base
                }));
                out.extend(a.critic_buffer[1..].iter().map(|&v| Setting {
                    critic_buffer: v,
                    ..base
                }));
                out.extend(a.action_weight[1..].iter().map(|&v| Setting {
                    action_weight: v,
                    ..base
                }));
                out.extend(a.duration[1..].iter().map(|&v| Setting {
                    duration: v,
                    ..base
                }));
                out.extend(a.pred_step[1..].iter().map(|&v| Setting {
                    pred_step: v,
                    ..base
                }));
                out.extend(
                    a.horizon[1..]
                        .iter()
                        .map(|&v| Setting { horizon: v, ..base }),
                );
            }
            Design::Full => {
                out.clear();
                for &critic_features in &a.critic_features {
                    for &critic_solve in &a.critic_solve {
                        for &critic_buffer in &a.critic_buffer {
                            for &action_weight in &a.action_weight {
                                for &duration in &a.duration {
                                    for &pred_step in &a.pred_step {
                                        for &horizon in &a.horizon {
                                            out.push(Setting {
                                                critic_features,
                                                critic_solve,
                                                critic_buffer,
                                                action_weight,
                                                duration,
                                                pred_step,
                                                horizon,
                                                dt: None,
                                                critic_pairing: CriticPairing::Applied,
                                            });
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        for x in &self.extra {
            let e = Setting {
                horizon: x.horizon,
                pred_step: x.pred_step,
                dt: x.dt,
                ..base
            };
            if !out.iter().any(|t| t.id() == e.id()) {
                out.push(e);
            }
        }
        out
    }

    /// The experiment of one setting, from the base experiment.
    pub fn experiment(&self, base: &ExperimentConfig, s: &Setting) -> ExperimentConfig {
        let mut c = base.clone();
        c.name = s.id();
        c.controllers = vec![Controller::Mpc, Controller::Rql, Controller::Sql];
        c.backends = vec![self.backend];
        c.horizons_s = vec![s.horizon];
        c.pred_step = s.pred_step;
        if let Some(dt) = s.dt {
            c.dt = dt;
        }
        c.duration = s.duration;
        c.runs = self.runs;
        c.weights[3] = s.action_weight;
        c.weights[4] = s.action_weight;
        c.critic_features = s.critic_features;
        c.critic_buffer = s.critic_buffer;
        c.critic_pairing = (!s.critic_pairing.is_applied()).then_some(s.critic_pairing);
        match s.critic_solve {
            CriticSolve::Ridge(l) => {
                c.critic_ridge = l;
                c.critic_bounds = None;
            }
            CriticSolve::Bounded => c.critic_bounds = Some(vec![0.0, 1000.0]),
        }
        if let Some(starts) = &self.starts {
            c.starts = starts.clone();
        }
        c.pretrained_backends = Vec::new();
        c.probe_every = usize::MAX;
        c.replay = None;
        c.sources = Default::default();
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_action_is_degenerate_and_two_are_not() {
        let w = [1.0, 10.0, 1.0, 0.0, 0.0];
        // N = 1: the only stage is the current state
        let r = degenerate_reason(1, &w).unwrap();
        assert!(r.contains("N = 1"), "{r}");
        assert_eq!(degenerate_reason(2, &w), None);
        assert_eq!(degenerate_reason(12, &w), None);
        // no state weight: nothing any action leads to is costed, at any N
        assert!(degenerate_reason(12, &[0.0, 0.0, 0.0, 1.0, 1.0]).is_some());
        assert_eq!(degenerate_reason(12, &[0.0, 0.0, 1.0, 0.0, 0.0]), None);
    }
}
