//! The environments' Rust side: the model plant (`Plant`), n of them stepped at once
//! (`PlantBatch`) and a logged recording (`Replay`), each over [`mpcrl::episode::env`].

use std::path::Path;

use mpcrl::episode::EpisodeConfig;
use mpcrl::error::InputError as BadInput;
use pyo3::prelude::*;

use crate::{episode_config, input, InputError};

/// What a plant's step returns: (observation, reward, terminated, truncated, true state,
/// physical action).
type Transition = ([f64; 3], f64, bool, bool, [f64; 3], [f64; 2]);

/// The model plant of an episode (exact unicycle step, seeded measurement noise, the actuator),
/// in the goal frame, with the episode's running cost: the core of `TurtleBot3-v0`
/// ([`mpcrl::episode::env::Env`]).
#[pyclass]
pub(crate) struct Plant {
    env: mpcrl::episode::env::Env,
}

/// The settings of an environment's episode from JSON, checked against `bound` (the observation
/// bound of an environment made earlier, [`mpcrl::episode::env::check_reach`]) when given.
fn env_config(config: &str, bound: Option<f64>) -> PyResult<EpisodeConfig> {
    let cfg = episode_config(ENV, config)?;
    if let Some(b) = bound {
        mpcrl::episode::env::check_reach(ENV, &cfg, b).map_err(input)?;
    }
    Ok(cfg)
}

/// The name of the model plant's environment in errors.
pub(crate) const ENV: &str = "TurtleBot3-v0";

fn transition(t: mpcrl::episode::env::Transition) -> Transition {
    (
        t.obs,
        t.reward,
        t.terminated,
        t.truncated,
        t.state,
        t.action,
    )
}

#[pymethods]
impl Plant {
    /// A plant at the start of an episode of the settings in `config` (JSON). With `bound`, the
    /// observation bound of an environment made earlier, an episode that could leave it (a
    /// reset's start or goal farther apart) is refused ([`mpcrl::episode::env::check_reach`]).
    #[new]
    #[pyo3(signature = (config, bound = None))]
    fn new(config: &str, bound: Option<f64>) -> PyResult<Self> {
        Ok(Plant {
            env: mpcrl::episode::env::Env::new(env_config(config, bound)?),
        })
    }

    /// How far from the goal an episode of these settings can get [m]: the observation
    /// space's bound ([`mpcrl::episode::env::reach`]).
    fn reach(&self) -> f64 {
        mpcrl::episode::env::reach(self.env.config())
    }

    /// The observed pose in the goal frame (noisy when the settings ask for noise), its heading
    /// held in [−π, π] against round-off (the observation space's closed ends).
    fn observe(&mut self) -> [f64; 3] {
        self.env.observe()
    }

    /// The true pose in the goal frame.
    fn state(&self) -> [f64; 3] {
        self.env.state()
    }

    /// Applies `action` for one control period. With `normalized`, the action is in the box
    /// [−1, 1]² and scaled by the profile's limits; otherwise it is physical (v [m/s], ω [rad/s]).
    /// Returns (the observation after the step, reward = −ρ(state, action)·δ from the true state
    /// before it, whether the true state after it is within the stabilisation tolerances,
    /// whether the episode's duration is reached, the true state after it, the physical action).
    /// A non-finite action, or one outside its box, is refused by name and never reaches the plant
    /// ([`mpcrl::episode::env::check_action`]).
    #[pyo3(signature = (action, normalized = false))]
    fn step(&mut self, action: Vec<f64>, normalized: bool) -> PyResult<Transition> {
        self.env
            .step(ENV, &action, normalized)
            .map(transition)
            .map_err(input)
    }

    /// The profile's limits (v_max [m/s], ω_max [rad/s]).
    fn limits(&self) -> (f64, f64) {
        let l = self.env.config().profile.limits();
        (l.v_max, l.omega_max)
    }

    /// The settings' weights, control period, steps and goal.
    fn settings(&self) -> (Vec<f64>, f64, usize, Vec<f64>) {
        let c = self.env.config();
        (c.weights.to_vec(), c.dt, c.steps, c.goal.to_vec())
    }
}

/// What a batch step returns, flat per environment: (observations 3n, rewards n, terminated n,
/// truncated n, true states 3n, physical actions 2n).
type BatchTransition = (Vec<f64>, Vec<f64>, Vec<bool>, Vec<bool>, Vec<f64>, Vec<f64>);

/// n model plants stepped in one call with the GIL released: the core of the vector form of
/// `TurtleBot3-v0`. Each is reset on its own (`reset_one`, from its settings' JSON); `step`
/// steps those of a mask.
#[pyclass]
pub(crate) struct PlantBatch {
    envs: Vec<Option<mpcrl::episode::env::Env>>,
}

#[pymethods]
impl PlantBatch {
    /// n plants, none reset yet.
    #[new]
    fn new(n: usize) -> PyResult<Self> {
        if n == 0 || n > 1 << 20 {
            return Err(InputError::new_err(format!(
                "num_envs: must be from 1 to {}, got {n}",
                1 << 20
            )));
        }
        Ok(PlantBatch {
            envs: (0..n).map(|_| None).collect(),
        })
    }

    /// Environment `i` at the start of an episode of `config` (JSON) within `bound` (as
    /// `Plant`); returns its first observation and true state.
    #[pyo3(signature = (i, config, bound = None))]
    fn reset_one(
        &mut self,
        i: usize,
        config: &str,
        bound: Option<f64>,
    ) -> PyResult<([f64; 3], [f64; 3])> {
        let n = self.envs.len();
        let slot = self
            .envs
            .get_mut(i)
            .ok_or_else(|| InputError::new_err(format!("reset: environment {i} of {n}")))?;
        let mut env = mpcrl::episode::env::Env::new(env_config(config, bound)?);
        let first = (env.observe(), env.state());
        *slot = Some(env);
        Ok(first)
    }

    /// Steps the environments whose `mask` entry is true with their actions (`actions` flat,
    /// two per environment, as `Plant.step`); the others' entries are zeros. Every stepped
    /// environment's action is checked before any plant moves: one bad action refuses the
    /// whole step, naming the environment, and so does one whose episode's duration is
    /// reached.
    #[pyo3(signature = (actions, mask, normalized = false))]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: Vec<f64>,
        mask: Vec<bool>,
        normalized: bool,
    ) -> PyResult<BatchTransition> {
        let n = self.envs.len();
        if actions.len() != 2 * n || mask.len() != n {
            return Err(InputError::new_err(format!(
                "actions: expected {n} actions of 2 numbers and a mask of {n}, got {} numbers and \
                 {} flags",
                actions.len(),
                mask.len()
            )));
        }
        for (i, env) in self.envs.iter().enumerate() {
            if !mask[i] {
                continue;
            }
            let name = format!("{ENV}[{i}]");
            let Some(env) = env else {
                return Err(InputError::new_err(format!("{name}: step before reset")));
            };
            mpcrl::episode::env::check_action(
                &name,
                &actions[2 * i..2 * i + 2],
                env.config().profile,
                normalized,
            )
            .map_err(input)?;
            if env.finished() {
                return Err(InputError::new_err(format!(
                    "{name}: step: the episode's duration is reached (the last step returned \
                     truncated): reset it"
                )));
            }
        }
        let envs = &mut self.envs;
        let out = py.detach(move || {
            let mut o: BatchTransition = (
                vec![0.0; 3 * n],
                vec![0.0; n],
                vec![false; n],
                vec![false; n],
                vec![0.0; 3 * n],
                vec![0.0; 2 * n],
            );
            for (i, env) in envs.iter_mut().enumerate() {
                let Some(env) = env.as_mut().filter(|_| mask[i]) else {
                    continue;
                };
                let t = env.step(ENV, &actions[2 * i..2 * i + 2], normalized)?;
                o.0[3 * i..3 * i + 3].copy_from_slice(&t.obs);
                o.1[i] = t.reward;
                o.2[i] = t.terminated;
                o.3[i] = t.truncated;
                o.4[i * 3..3 * i + 3].copy_from_slice(&t.state);
                o.5[2 * i..2 * i + 2].copy_from_slice(&t.action);
            }
            Ok::<_, BadInput>(o)
        });
        out.map_err(input)
    }
}

/// A logged recording stepped as an environment (the core of `TurtleBot3Replay-v0`): the
/// settings checked as an episode file's, the logged poses in the goal frame, the end of the
/// log `truncated` and no step past it ([`mpcrl::episode::env::Replay`]).
#[pyclass]
pub(crate) struct Replay {
    replay: mpcrl::episode::env::Replay,
}

/// What a replay step returns: (observation, reward, truncated, time [s], logged action).
type ReplayTransition = ([f64; 3], f64, bool, f64, [f64; 2]);

#[pymethods]
impl Replay {
    /// The recording at `path` (`default`: the embedded one) resampled to `dt`, seen from
    /// `goal`, with the running cost's `weights` and the `profile`'s limits.
    #[new]
    fn new(
        py: Python<'_>,
        path: String,
        dt: f64,
        goal: Vec<f64>,
        weights: Vec<f64>,
        profile: &str,
    ) -> PyResult<Self> {
        let set = mpcrl::episode::env::ReplaySettings::validate(
            "TurtleBot3Replay-v0",
            &goal,
            &weights,
            dt,
            profile,
        )
        .map_err(input)?;
        let replay = py
            .detach(|| mpcrl::episode::env::Replay::load(Path::new(&path), set))
            .map_err(input)?;
        Ok(Replay { replay })
    }

    /// Back to the first pose; returns it and its time.
    fn reset(&mut self) -> ([f64; 3], f64) {
        (self.replay.reset(), self.replay.t[0])
    }

    /// One step with the physical action `action`.
    fn step(&mut self, action: Vec<f64>) -> PyResult<ReplayTransition> {
        let s = self.replay.step(&action).map_err(input)?;
        Ok((s.obs, s.reward, s.truncated, s.t, s.logged_action))
    }

    /// Whether the log has ended.
    fn ended(&self) -> bool {
        self.replay.ended()
    }

    /// (times, poses in the goal frame, logged actions, where the actions came from).
    #[allow(clippy::type_complexity)]
    fn data(&self) -> (Vec<f64>, Vec<[f64; 3]>, Vec<[f64; 2]>, String) {
        let r = &self.replay;
        (
            r.t.clone(),
            r.poses.clone(),
            r.logged.clone(),
            r.action_source.clone(),
        )
    }

    /// The checked settings: (goal, weights, dt, the profile's limits).
    fn settings(&self) -> (Vec<f64>, Vec<f64>, f64, (f64, f64)) {
        let s = &self.replay.settings;
        let l = s.profile.limits();
        (
            s.goal.to_vec(),
            s.weights.to_vec(),
            s.dt,
            (l.v_max, l.omega_max),
        )
    }
}
