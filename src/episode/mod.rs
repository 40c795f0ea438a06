//! Closed-loop episodes: the runner and its result (settings in [`config`]).
//!
//! Each control period δ = `dt` the episode observes the plant, expresses the pose in the goal
//! frame (heading error wrapped into [−π, π]), updates the critic (RQL/SQL, every
//! `critic_period` steps, before the actor), and takes one step of the [`Stepper`]: the actor
//! problem warm-started by the previous solution shifted one stage, judged by the harness. An
//! action that is not usable is never sent: the stepper's fallback (the shifted previous first
//! action, saturated) is applied and counted.

mod actor;
mod config;
mod critic_fields;
pub mod env;
mod metrics;
mod record;

use std::time::Duration;

use serde::{Deserialize, Serialize};

pub use actor::{Acted, Actor};
pub use config::{CriticInit, EpisodeConfig, RawEpisode};
pub use metrics::{
    held, hold_distance, stabilisation_time, within_tolerance, HOLD_S, STABLE_DISTANCE_M,
    STABLE_HEADING_RAD,
};
pub use record::{simulate, write_dataset, Manifest};

use crate::cost::{chi, running_cost, Features};
use crate::critic::{EpisodeDiagnostics, QReturn, TdCritic};
use crate::error::{HarnessError, InputError};
use crate::model::Pose;
use crate::plant::{ModelPlant, Plant};
use crate::runner::{SolveCounts, SolveRecord, Step, StepperOptions};
use crate::stats::{Latency, LatencySketch};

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
    /// The actor's solve (its fields written beside the others).
    #[serde(flatten)]
    pub solve: SolveRecord,
    /// Whether the solver's action was replaced by the fallback.
    pub fallback: bool,
    /// RMS TD residual of the critic update at this step (RQL/SQL, when one was accepted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub td_rms: Option<f64>,
    /// ‖ϑ_new − ϑ_old‖₂ of the critic update accepted at this step (RQL/SQL).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_weight_change: Option<f64>,
    /// The held-out TD residual of this step's transition (χₖ₋₁, χₖ), evaluated at the weights in
    /// use before it entered the buffer: ϑ·φ(χₖ₋₁) − γ ϑ·φ(χₖ) − ρ(χₖ₋₁) (RQL/SQL, from step 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_heldout_td: Option<f64>,
    /// The smallest eigenvalue of the critic's action block after the update accepted at this
    /// step ([`crate::critic::action_block_min_eig`]; RQL/SQL).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_action_eig_min: Option<f64>,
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
    /// Σ ‖ϑ_new − ϑ_old‖₂ over the accepted updates (None in files written before it).
    #[serde(default)]
    pub weight_change_total: Option<f64>,
    /// RMS over the episode of the held-out TD residuals ([`StepRecord::critic_heldout_td`]).
    #[serde(default)]
    pub heldout_td_rms: Option<f64>,
    /// The trend of the held-out TD residual: relative to the TD target, its RMS over the second
    /// half of the steps ÷ over the first ([`EpisodeDiagnostics::heldout_trend`]; below 1: improving).
    #[serde(default)]
    pub heldout_td_trend: Option<f64>,
    /// Q̂ₖ(χₖ) at the weights in use at step k against the closed loop's Monte-Carlo return
    /// Gₖ = Σ_{j≥k} γ^{j−k} ρ(χⱼ) over the rest of the episode, over its first half of steps.
    #[serde(default)]
    pub q_return: Option<QReturn>,
    /// The smallest eigenvalue of the action block over the accepted updates (None without one).
    #[serde(default)]
    pub action_eig_min: Option<f64>,
    /// The smallest eigenvalue of the action block at the final weights.
    #[serde(default)]
    pub action_eig_final: Option<f64>,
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
    /// Claimed statuses, verified and failed solves.
    pub solves: SolveCounts,
    /// Steps where the fallback action was applied.
    pub fallbacks: u64,
    /// Σₖ (vₖ² + ωₖ²)·δ over the applied actions [m²/s + rad²/s], measured while the episode ran
    /// (0 in files written before it; see [`EpisodeResult::control_effort`]).
    #[serde(default)]
    pub control_effort: f64,
    /// The first time after which the true state stays within [`STABLE_DISTANCE_M`] and
    /// [`STABLE_HEADING_RAD`] of the goal to the end [s] (None if it never does, or in files
    /// written before it; see [`stabilisation_time`]).
    #[serde(default)]
    pub stabilisation_time_s: Option<f64>,
    /// Critic summary (RQL and SQL).
    pub critic: Option<CriticSummary>,
    /// Per-step records.
    pub records: Vec<StepRecord>,
}

impl EpisodeResult {
    /// The control effort Σₖ (vₖ² + ωₖ²)·δ over the applied actions [m²/s + rad²/s], the
    /// paper's effort measure beside the accumulated cost: from the records when the episode kept
    /// them (also in files written before the field), else the stored
    /// [`control_effort`](Self::control_effort) field.
    pub fn control_effort(&self) -> f64 {
        if self.records.is_empty() {
            return self.control_effort;
        }
        self.records
            .iter()
            .map(|r| r.action[0] * r.action[0] + r.action[1] * r.action[1])
            .sum::<f64>()
            * self.config.dt
    }
}

/// Runs an episode on the model plant described by `cfg`.
pub fn run(cfg: &EpisodeConfig) -> Result<EpisodeResult, HarnessError> {
    let mut plant = ModelPlant::with_actuator(cfg.start, cfg.noise_std, cfg.actuator(), cfg.seed);
    run_on(cfg, &mut plant)
}

/// The most steps an episode keeps in memory (about 180 bytes each); longer episodes stream their
/// records ([`run_streaming`], `mpcrl episode --records FILE`), up to the 10⁸ steps a
/// configuration may ask for.
pub const MAX_KEPT_STEPS: usize = 1_000_000;

/// Runs an episode of `cfg` on any plant, keeping every step in the result (at most
/// [`MAX_KEPT_STEPS`]: a longer episode is refused before it starts).
pub fn run_on(cfg: &EpisodeConfig, plant: &mut dyn Plant) -> Result<EpisodeResult, HarnessError> {
    check_kept_steps(cfg.steps, cfg.dt).map_err(|m| InputError::field("episode", "duration", m))?;
    run_inner(cfg, plant, None)
}

/// Refuses an episode of `steps` steps whose records would be kept in memory above
/// [`MAX_KEPT_STEPS`].
pub fn check_kept_steps(steps: usize, dt: f64) -> Result<(), String> {
    if steps > MAX_KEPT_STEPS {
        return Err(format!(
            "{steps} steps of {dt} s; an episode keeps at most {MAX_KEPT_STEPS} steps in memory (stream longer ones with `mpcrl episode --records FILE`)"
        ));
    }
    Ok(())
}

/// A consumer of streamed step records.
pub type RecordSink<'a> = &'a mut dyn FnMut(&StepRecord) -> std::io::Result<()>;

/// Runs an episode on the model plant, handing every step to `sink` instead of keeping it: memory
/// stays the same however long the episode (latency percentiles then come from a fixed-size
/// log histogram, within 1.2 %; the maximum is exact). `records` of the result is empty.
pub fn run_streaming(
    cfg: &EpisodeConfig,
    sink: RecordSink<'_>,
) -> Result<EpisodeResult, HarnessError> {
    let mut plant = ModelPlant::with_actuator(cfg.start, cfg.noise_std, cfg.actuator(), cfg.seed);
    run_inner(cfg, &mut plant, Some(sink))
}

/// The stepper options of an episode's settings.
pub fn stepper_options(cfg: &EpisodeConfig) -> StepperOptions {
    StepperOptions {
        settings: match &cfg.backend_settings {
            Some(s) if s.kind() == cfg.backend => s.clone(),
            _ => mpcrl_solvers::BackendSettings::default_for(cfg.backend),
        },
        faults: cfg.faults.clone(),
        deadline: cfg
            .deadline_s
            .and_then(|d| Duration::try_from_secs_f64(d).ok()),
        tol: cfg.stationarity_tol,
        deadline_fallback: cfg.deadline_fallback,
    }
}

/// Runs an episode of `cfg` on `plant`, keeping its step records, or handing each to `sink`.
fn run_inner(
    cfg: &EpisodeConfig,
    plant: &mut dyn Plant,
    mut sink: Option<RecordSink<'_>>,
) -> Result<EpisodeResult, HarnessError> {
    let mut actor = Actor::new(cfg)?;
    let mut tally = Tally::new(cfg, sink.is_some());
    let mut env = crate::episode::env::Env::on(cfg.clone(), plant);
    for k in 0..cfg.steps {
        // a stop asked for by SIGINT/SIGTERM drops this episode (it is rerun on resume)
        HarnessError::check_interrupt()?;
        let truth = env.state();
        let acted = actor.act(env.observe());
        let step = &acted.step;
        let j = &step.judged;
        let action = step.action;
        let stage_cost = tally.step(cfg, k, step, &truth);
        env.apply(action)
            .map_err(|msg| HarnessError::Plant { msg })?;
        let record = StepRecord {
            t: k as f64 * cfg.dt,
            state: truth,
            action,
            stage_cost,
            solve: SolveRecord::of(j),
            fallback: step.fallback,
            td_rms: acted.td_rms,
            critic_weight_change: acted.weight_change.filter(|v| v.is_finite()),
            critic_heldout_td: acted.heldout.filter(|v| v.is_finite()),
            critic_action_eig_min: acted.eig.filter(|v| v.is_finite()),
        };
        match sink.as_mut() {
            Some(f) => f(&record).map_err(|e| HarnessError::io("step records", e))?,
            None => tally.records.push(record),
        }
    }
    let final_state = env.state();
    Ok(EpisodeResult {
        config: cfg.clone(),
        bounds_handling: actor.bounds_handling().to_string(),
        accumulated_cost: tally.acc,
        final_state,
        final_distance: final_state[0].hypot(final_state[1]),
        final_heading_error: final_state[2].abs(),
        steps: cfg.steps,
        latency_s: tally.latency(),
        solves: tally.solves,
        fallbacks: tally.fallbacks,
        control_effort: tally.measures.effort(cfg.dt),
        stabilisation_time_s: tally
            .measures
            .stabilisation_time(cfg.steps, cfg.dt, &final_state),
        critic: actor
            .into_critic()
            .map(|(c, d)| critic_summary(cfg, &c, &d)),
        records: tally.records,
    })
}

/// What an episode adds up over its steps: records (unless streamed), solve times (a sketch
/// when streamed), solve counts, fallbacks, the accumulated cost and the running measures.
struct Tally {
    /// Whether the records are streamed (then the solve times go to `sketch`).
    streaming: bool,
    /// The kept step records.
    records: Vec<StepRecord>,
    /// The solve times [s] (kept episodes).
    times: Vec<f64>,
    /// The solve times' histogram (streamed episodes).
    sketch: LatencySketch,
    /// The solves by outcome.
    solves: SolveCounts,
    /// Steps that applied the fallback.
    fallbacks: u64,
    /// The accumulated cost.
    acc: f64,
    /// Control effort and stabilisation.
    measures: metrics::Running,
}

impl Tally {
    /// Nothing added yet, room for the kept records and times of `cfg`'s steps.
    fn new(cfg: &EpisodeConfig, streaming: bool) -> Self {
        let cap = if streaming { 0 } else { cfg.steps.min(1 << 20) };
        Tally {
            streaming,
            records: Vec::with_capacity(cap),
            times: Vec::with_capacity(cap),
            sketch: LatencySketch::default(),
            solves: SolveCounts::default(),
            fallbacks: 0,
            acc: 0.0,
            measures: metrics::Running::default(),
        }
    }

    /// Adds step `k` (its solve and action, from the true state `truth`); returns its stage cost.
    fn step(&mut self, cfg: &EpisodeConfig, k: usize, step: &Step, truth: &Pose) -> f64 {
        let j = &step.judged;
        if self.streaming {
            self.sketch.add(j.time_s);
        } else {
            self.times.push(j.time_s);
        }
        self.solves.add(j);
        self.fallbacks += u64::from(step.fallback);
        let action = step.action;
        let stage_cost = running_cost(&cfg.weights, &chi(*truth, action));
        self.acc += stage_cost * cfg.dt;
        self.measures.step(k as f64 * cfg.dt, truth, &action);
        stage_cost
    }

    /// The solve-time statistics (from the sketch when streamed).
    fn latency(&self) -> Latency {
        if self.streaming {
            self.sketch.latency()
        } else {
            Latency::of(&self.times)
        }
    }
}

/// The critic's summary at the end of an episode.
fn critic_summary(cfg: &EpisodeConfig, c: &TdCritic, d: &EpisodeDiagnostics) -> CriticSummary {
    let finite = |v: f64| v.is_finite().then_some(v);
    CriticSummary {
        features: cfg.critic_features,
        theta: c.theta().to_vec(),
        updates: c.updates(),
        rejected: c.rejected(),
        td_rms_last: finite(c.last_td_rms()),
        weight_change_total: finite(d.weight_change_total),
        heldout_td_rms: d.heldout_rms().and_then(finite),
        heldout_td_trend: d.heldout_trend(),
        q_return: d.q_return(),
        action_eig_min: d.eig_min().and_then(finite),
        action_eig_final: finite(c.action_eig_min()),
    }
}
