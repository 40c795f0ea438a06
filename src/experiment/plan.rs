//! The plan of a run: every episode with its settings and file id.

use mpcrl_solvers::BackendKind;

use super::ExperimentConfig;
use crate::actor::Controller;
use crate::episode::EpisodeConfig;
use crate::input::InputError;
use crate::results::{horizon_ms, CriticMode};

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

/// The id of a planned episode (its file is `episodes/<id>.json`).
pub(crate) fn episode_id(
    controller: Controller,
    backend: BackendKind,
    h: f64,
    start: usize,
    run: usize,
    mode: CriticMode,
    episode: usize,
) -> String {
    match mode {
        CriticMode::Warmup => format!(
            "{}-{}-h{}ms-s{start}-warmup",
            controller.name(),
            backend.name(),
            horizon_ms(h)
        ),
        _ => format!(
            "{}-{}-h{}ms-s{start}-r{run}-{}{}",
            controller.name(),
            backend.name(),
            horizon_ms(h),
            mode.name(),
            if episode > 0 {
                format!("-e{episode}")
            } else {
                String::new()
            }
        ),
    }
}

#[allow(clippy::too_many_arguments)]
fn plan_one(
    c: &ExperimentConfig,
    origin: &str,
    controller: Controller,
    backend: BackendKind,
    h: f64,
    start: usize,
    run: usize,
    mode: CriticMode,
    episode: usize,
    draws: Option<&crate::plant::draws::Draws>,
) -> Result<Planned, InputError> {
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
    let id = episode_id(controller, backend, h, start, run, mode, episode);
    Ok(Planned {
        id,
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
                    for run in 0..c.runs {
                        p1.push(plan_one(
                            c, origin, controller, backend, h, start, run, mode, 0, draws,
                        )?);
                    }
                    if controller.uses_critic() && c.pretrained_backends.contains(&backend) {
                        p1.push(plan_one(
                            c,
                            origin,
                            controller,
                            backend,
                            h,
                            start,
                            0,
                            CriticMode::Warmup,
                            0,
                            draws,
                        )?);
                        for run in 0..c.runs {
                            p2.push(plan_one(
                                c,
                                origin,
                                controller,
                                backend,
                                h,
                                start,
                                run,
                                CriticMode::Pretrained,
                                0,
                                draws,
                            )?);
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
                            list.push(plan_one(
                                c, origin, controller, backend, h, start, run, mode, episode, draws,
                            )?);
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
