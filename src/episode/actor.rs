//! The controller of an episode on its own: the runner's stepper, the critic and its learning,
//! and the heading continuation — what an episode does at each step before its plant moves. An
//! episode ([`super::run`]) drives one; so can any caller that owns the plant (the Python
//! bindings' `Controller`), with the same arithmetic step for step.

use crate::cost::{chi, Critic, CHI};
use crate::critic::{EpisodeDiagnostics, TdCritic, TdSettings};
use crate::error::HarnessError;
use crate::model::Pose;
use crate::runner::{Step, Stepper};

use super::{stepper_options, CriticInit, EpisodeConfig};

/// One control step of an [`Actor`]: the step (action, judged solve, fallback) and what the
/// critic did before it (an update's TD RMS, weight change and smallest action eigenvalue) and
/// after it (the step's held-out TD error).
#[derive(Clone, Debug)]
pub struct Acted {
    /// The runner's step.
    pub step: Step,
    /// TD RMS of the critic update before the solve (None without one).
    pub td_rms: Option<f64>,
    /// Weight change of that update.
    pub weight_change: Option<f64>,
    /// Smallest action eigenvalue after that update.
    pub eig: Option<f64>,
    /// The step's held-out TD error (RQL/SQL).
    pub heldout: Option<f64>,
}

/// The controller of an episode of `cfg`: a stepper (warm start by shifting) and, for RQL/SQL,
/// the online critic learning from what it sees.
pub struct Actor {
    cfg: EpisodeConfig,
    learner: Learner,
    stepper: Stepper,
    /// The heading seen at the previous step (see `continue_heading`).
    seen_heading: Option<f64>,
    /// Steps taken.
    k: usize,
    /// The action applied at the previous step (zero before the first: the robot at rest).
    previous_action: [f64; 2],
}

impl Actor {
    /// The controller at the start of an episode of `cfg` (its initial critic, no warm start).
    pub fn new(cfg: &EpisodeConfig) -> Result<Self, HarnessError> {
        let learner = Learner::new(cfg);
        let spec = cfg.actor_spec(learner.critic.as_ref().map(|c| Critic {
            features: cfg.critic_features,
            theta: c.theta().to_vec(),
        }));
        let stepper = Stepper::new(spec, &stepper_options(cfg))?;
        Ok(Actor {
            cfg: cfg.clone(),
            learner,
            stepper,
            seen_heading: None,
            k: 0,
            previous_action: [0.0; 2],
        })
    }

    /// One control step from the pose `observed` in the goal frame: the critic's update when one
    /// is due, the solve from the seen state, and the critic's new sample.
    pub fn act(&mut self, observed: Pose) -> Acted {
        let mut seen = observed;
        seen[2] = crate::model::continue_heading(seen[2], self.seen_heading);
        self.seen_heading = Some(seen[2]);
        let (td_rms, weight_change, eig) =
            self.learner.update(&self.cfg, self.k, &mut self.stepper);
        let step = self.stepper.step(seen);
        let paired = match self.cfg.critic_pairing {
            crate::critic::CriticPairing::Applied => step.action,
            crate::critic::CriticPairing::PreviousAction => self.previous_action,
        };
        self.previous_action = step.action;
        let heldout = self.learner.learn(chi(seen, paired));
        self.k += 1;
        Acted {
            step,
            td_rms,
            weight_change,
            eig,
            heldout,
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> usize {
        self.k
    }

    /// How the backend honours the bounds.
    pub fn bounds_handling(&self) -> &str {
        self.stepper.bounds_handling()
    }

    /// The critic weights now (RQL/SQL).
    pub fn critic_weights(&self) -> Option<&[f64]> {
        self.learner.critic.as_ref().map(|c| c.theta())
    }

    /// The critic and its diagnostics at the end (both for RQL/SQL, None for MPC).
    pub(super) fn into_critic(self) -> Option<(TdCritic, EpisodeDiagnostics)> {
        self.learner.critic.zip(self.learner.diagnostics)
    }
}

/// The episode's critic (RQL and SQL) and its diagnostics; both `None` for MPC.
struct Learner {
    /// The critic.
    critic: Option<TdCritic>,
    /// Its diagnostics over the episode.
    diagnostics: Option<EpisodeDiagnostics>,
}

impl Learner {
    /// The initial critic of `cfg` and empty diagnostics.
    fn new(cfg: &EpisodeConfig) -> Self {
        let critic = initial_critic(cfg);
        let diagnostics = critic
            .as_ref()
            .map(|_| EpisodeDiagnostics::new(cfg.gamma, cfg.steps));
        Learner {
            critic,
            diagnostics,
        }
    }

    /// Updates the critic at step `k` when an update is due (every `critic_period` steps) and
    /// succeeds, handing the stepper its new weights; returns the update's TD RMS, weight change and
    /// smallest action eigenvalue (all `None` without an update).
    fn update(
        &mut self,
        cfg: &EpisodeConfig,
        k: usize,
        stepper: &mut Stepper,
    ) -> (Option<f64>, Option<f64>, Option<f64>) {
        let (mut td_rms, mut weight_change, mut eig) = (None, None, None);
        if let (Some(c), Some(d)) = (self.critic.as_mut(), self.diagnostics.as_mut()) {
            if !cfg.critic_frozen && k > 0 && k.is_multiple_of(cfg.critic_period) && c.update() {
                stepper.problem_mut().set_critic_weights(c.theta());
                td_rms = Some(c.last_td_rms());
                d.updated(c.last_weight_change(), c.action_eig_min());
                weight_change = Some(c.last_weight_change());
                eig = Some(c.action_eig_min());
            }
        }
        (td_rms, weight_change, eig)
    }

    /// Scores the step's `sample` (seen state and action) and adds it to the critic's buffer;
    /// returns its held-out TD error.
    fn learn(&mut self, sample: [f64; CHI]) -> Option<f64> {
        let (Some(c), Some(d)) = (self.critic.as_mut(), self.diagnostics.as_mut()) else {
            return None;
        };
        let score = c.score(&sample);
        d.step(&score);
        let heldout = score.heldout;
        c.push(sample);
        heldout
    }
}

/// The episode's critic (for RQL and SQL): its initial weights from a pre-trained critic or
/// the configured start.
fn initial_critic(cfg: &EpisodeConfig) -> Option<TdCritic> {
    cfg.controller.uses_critic().then(|| {
        let f = cfg.critic_features;
        let mut theta = match (&cfg.critic_initial, cfg.critic_init) {
            (Some(c), _) => c.theta.clone(),
            (None, CriticInit::RunningCost) => f.weights_of_running_cost(&cfg.weights),
            (None, CriticInit::Zeros) => vec![0.0; f.len()],
            (None, CriticInit::Ones) => vec![1.0; f.len()],
        };
        theta.iter_mut().for_each(|t| *t *= cfg.critic_init_scale);
        TdCritic::new(
            TdSettings {
                features: f,
                buffer: cfg.critic_buffer,
                gamma: cfg.gamma,
                ridge: cfg.critic_ridge,
                bounds: cfg.critic_bounds,
                max_weight: cfg.critic_max_weight,
            },
            cfg.weights,
            theta,
        )
    })
}
