//! The plan of a run: every episode with its settings and file id.

use mpcrl_solvers::BackendKind;

use crate::actor::Controller;
use crate::config::horizon_ms;
use crate::config::ExperimentConfig;
use crate::episode::EpisodeConfig;
use crate::input::InputError;
use crate::results::CriticMode;

/// One planned episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Planned {
    /// File-name id.
    pub id: String,
    /// Controller.
    pub controller: Controller,
    /// Backend.
    pub backend: BackendKind,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Start index.
    pub start: usize,
    /// Run index.
    pub run: usize,
    /// Critic mode.
    pub mode: CriticMode,
    /// Index of the episode in its learning chain (0: the first, or the only one).
    pub episode: usize,
    /// Settings (for `pretrained` and later episodes of a chain, filled once the episode they
    /// continue is done).
    pub cfg: EpisodeConfig,
}

/// Which episode of an experiment: its controller, backend, horizon, start, run, critic mode and
/// index in its learning chain.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Slot {
    pub controller: Controller,
    pub backend: BackendKind,
    pub h: f64,
    pub start: usize,
    pub run: usize,
    pub mode: CriticMode,
    pub episode: usize,
}

impl Slot {
    /// The id of the episode (its file is `episodes/<id>.json`).
    pub(crate) fn id(&self) -> String {
        let (c, b, ms, start) = (
            self.controller.name(),
            self.backend.name(),
            horizon_ms(self.h),
            self.start,
        );
        match self.mode {
            CriticMode::Warmup => format!("{c}-{b}-h{ms}ms-s{start}-warmup"),
            mode => format!(
                "{c}-{b}-h{ms}ms-s{start}-r{}-{}{}",
                self.run,
                mode.name(),
                if self.episode > 0 {
                    format!("-e{}", self.episode)
                } else {
                    String::new()
                }
            ),
        }
    }
}

fn plan_one(
    c: &ExperimentConfig,
    origin: &str,
    slot: Slot,
    draws: Option<&crate::plant::draws::Draws>,
) -> Result<Planned, InputError> {
    let Slot {
        controller,
        backend,
        h,
        start,
        run,
        mode,
        episode,
    } = slot;
    let seed = match mode {
        CriticMode::Warmup => c.seed + 1_000_000 + start as u64 * 1000,
        // later episodes of a learning chain: other noise draws, the same for every controller
        _ => c.seed + start as u64 * 1000 + run as u64 + episode as u64 * 10_000_000,
    };
    let mut raw = c.episode_raw(controller, backend, h, start, seed);
    if let Some(d) = draws {
        // the robot of this (start, run, episode), the same for every controller
        raw.actuator_lag = None;
        raw.plant = Some(d.pick(seed).actuator);
    }
    if mode == CriticMode::Warmup {
        // a warm-up learns from the configured start, whatever the episodes it pre-trains keep
        raw.critic_frozen = None;
        raw.critic_init_scale = None;
    }
    let mut cfg = raw.validate(origin)?;
    cfg.backend_settings = Some(c.backend_settings(backend)?);
    Ok(Planned {
        id: slot.id(),
        controller,
        backend,
        horizon_s: h,
        start,
        run,
        mode,
        episode,
        cfg,
    })
}

/// The episodes of phase 1 (everything but the pre-trained ones) and phase 2 (pre-trained; their
/// critics are filled from the warm-ups).
pub fn plan(
    c: &ExperimentConfig,
    origin: &str,
) -> Result<(Vec<Planned>, Vec<Planned>), InputError> {
    let (mut p1, mut p2) = (Vec::new(), Vec::new());
    let loaded = draws_of(c)?;
    let draws = loaded.as_ref();
    for &controller in &c.controllers {
        for &backend in &c.backends {
            for &h in &c.horizons_s {
                for start in 0..c.starts.len() {
                    let mode = if controller.uses_critic() {
                        CriticMode::Online
                    } else {
                        CriticMode::None
                    };
                    let slot = Slot {
                        controller,
                        backend,
                        h,
                        start,
                        run: 0,
                        mode,
                        episode: 0,
                    };
                    for run in 0..c.runs {
                        p1.push(plan_one(c, origin, Slot { run, ..slot }, draws)?);
                    }
                    if controller.uses_critic() && c.pretrained_backends.contains(&backend) {
                        let warmup = Slot {
                            mode: CriticMode::Warmup,
                            ..slot
                        };
                        p1.push(plan_one(c, origin, warmup, draws)?);
                        for run in 0..c.runs {
                            let pretrained = Slot {
                                run,
                                mode: CriticMode::Pretrained,
                                ..slot
                            };
                            p2.push(plan_one(c, origin, pretrained, draws)?);
                        }
                    }
                }
            }
        }
    }
    Ok((p1, p2))
}

/// The later episodes of the learning chains (`learning_episodes` = K): list j − 1 holds
/// episode j (1 ≤ j < K) of every chain, every controller × backend × horizon × start × run
/// with an online critic (MPC with none); their critics are filled from episode j − 1.
pub fn plan_learning(c: &ExperimentConfig, origin: &str) -> Result<Vec<Vec<Planned>>, InputError> {
    let k = c.learning_episodes.unwrap_or(1);
    let mut out = Vec::new();
    let loaded = draws_of(c)?;
    let draws = loaded.as_ref();
    for episode in 1..k {
        let mut list = Vec::new();
        for &controller in &c.controllers {
            let mode = if controller.uses_critic() {
                CriticMode::Online
            } else {
                CriticMode::None
            };
            for &backend in &c.backends {
                for &h in &c.horizons_s {
                    for start in 0..c.starts.len() {
                        for run in 0..c.runs {
                            let slot = Slot {
                                controller,
                                backend,
                                h,
                                start,
                                run,
                                mode,
                                episode,
                            };
                            list.push(plan_one(c, origin, slot, draws)?);
                        }
                    }
                }
            }
        }
        out.push(list);
    }
    Ok(out)
}

/// The actuators an experiment's runs draw from (`[plant_draws]`), loaded once per plan.
fn draws_of(c: &ExperimentConfig) -> Result<Option<crate::plant::draws::Draws>, InputError> {
    c.plant_draws.as_ref().map(|d| d.load()).transpose()
}
