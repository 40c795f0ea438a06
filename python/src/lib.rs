//! `mpcrl._core`: the Rust side of the Python package. Settings cross the boundary as JSON text
//! (the fields of an episode file, the problem-file form), numbers as floats; the Python layer
//! (`python/mpcrl/`) makes numpy arrays, the Gymnasium environment and the frames. Every error is
//! the harness's own message, raised as `mpcrl.InputError` (a `ValueError`), `FileNotFoundError`
//! or `RuntimeError`; no entry point unwraps.

use std::path::Path;
use std::sync::{Mutex, MutexGuard};

use mpcrl::episode::{Actor, EpisodeConfig, RawEpisode};
use mpcrl::error::{HarnessError, InputError as BadInput};
use mpcrl::model::{to_goal_frame, Pose};
use mpcrl::plant::{ModelPlant, Plant as _};
use mpcrl::solvers::BackendKind;
use pyo3::create_exception;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

create_exception!(
    mpcrl,
    InputError,
    PyValueError,
    "Bad input, named as the CLI names it."
);

/// The Python exception of a harness error: a missing file as `FileNotFoundError`, other input
/// as `InputError`, the rest as `RuntimeError`; the message is the CLI's.
fn raise(e: HarnessError) -> PyErr {
    match &e {
        HarnessError::Input(BadInput::Io { cause, .. })
            if cause.kind() == std::io::ErrorKind::NotFound =>
        {
            PyFileNotFoundError::new_err(e.to_string())
        }
        HarnessError::Input(_) => InputError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

fn input(e: BadInput) -> PyErr {
    raise(HarnessError::Input(e))
}

/// An episode's settings from the JSON text of its fields (those of an episode file); `origin`
/// names them in errors.
fn episode_config(origin: &str, json: &str) -> PyResult<EpisodeConfig> {
    let raw: RawEpisode = mpcrl::input::parse_json(origin, json).map_err(input)?;
    raw.validate(origin).map_err(input)
}

fn backend(name: &str) -> PyResult<BackendKind> {
    name.parse()
        .map_err(|e: String| InputError::new_err(format!("backend: {e}")))
}

/// Checks an action (or observation) of `n` finite numbers; the error names `what`.
fn finite<const N: usize>(what: &str, v: &[f64]) -> PyResult<[f64; N]> {
    if v.len() != N {
        return Err(InputError::new_err(format!(
            "{what}: has {} values, expected {N}",
            v.len()
        )));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(InputError::new_err(format!(
            "{what}[{i}]: is not a finite number ({})",
            v[i]
        )));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(v);
    Ok(out)
}

/// Solves a problem file (`path`) or its JSON text (`text`, named `origin`) with `backend`,
/// `repeat` times from `warm_start` (default zeros), judged at relative stationarity `tol`;
/// returns the JSON of `mpcrl solve --json`. The GIL is released while solving.
#[pyfunction]
#[pyo3(signature = (backend, tol, repeat, path=None, text=None, origin="<problem>", warm_start=None))]
#[allow(clippy::too_many_arguments)]
fn solve(
    py: Python<'_>,
    backend: &str,
    tol: f64,
    repeat: u32,
    path: Option<String>,
    text: Option<String>,
    origin: &str,
    warm_start: Option<Vec<f64>>,
) -> PyResult<String> {
    let kind = self::backend(backend)?;
    if let Err(e) = mpcrl::solvers::stationarity::check_tol(tol) {
        return Err(InputError::new_err(format!("tol: {e}")));
    }
    let origin = origin.to_string();
    let out = py.detach(move || match (path, text) {
        (Some(p), None) => match warm_start {
            None => mpcrl::solve::solve_file(Path::new(&p), kind, repeat, None, tol),
            Some(x0) => {
                let text = mpcrl::input::read_text(Path::new(&p))?;
                mpcrl::solve::solve_text(&p, &text, kind, repeat, Some(x0), tol)
            }
        },
        (None, Some(t)) => mpcrl::solve::solve_text(&origin, &t, kind, repeat, warm_start, tol),
        _ => Err(HarnessError::Input(BadInput::field(
            "solve",
            "problem",
            "give exactly one of a path and a problem",
        ))),
    });
    let out = out.map_err(raise)?;
    serde_json::to_string(&out).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The actor of an episode as a stateful controller: `act(obs)` solves from an observation in
/// the goal frame (warm-started by shifting; RQL/SQL learn their critic online), exactly as
/// `mpcrl episode` does at each step. It may be used from any thread: one lock serialises the
/// calls, which the GIL does not hold while solving.
#[pyclass]
struct Controller {
    cfg: EpisodeConfig,
    actor: Mutex<Actor>,
}

impl Controller {
    /// The actor, locked; a lock left by a call that failed half-way is an error, not a panic.
    fn actor(&self) -> PyResult<MutexGuard<'_, Actor>> {
        self.actor.lock().map_err(|_| {
            PyRuntimeError::new_err(
                "Controller: an earlier call failed half-way; make a new Controller",
            )
        })
    }
}

#[pymethods]
impl Controller {
    /// A controller from the JSON of an episode's settings.
    #[new]
    fn new(config: &str) -> PyResult<Self> {
        let cfg = episode_config("Controller", config)?;
        let actor = Mutex::new(Actor::new(&cfg).map_err(raise)?);
        Ok(Controller { cfg, actor })
    }

    /// The action for the observation `obs` ([x, y, θ] in the goal frame) and what the solve
    /// was: (v, ω, claimed status, verified, solve time [s], fallback, the whole step's time in
    /// Rust [s]: solve, verification, critic update and the warm start's shift).
    fn act(
        &self,
        py: Python<'_>,
        obs: Vec<f64>,
    ) -> PyResult<(f64, f64, String, bool, f64, bool, f64)> {
        let seen: Pose = finite("obs", &obs)?;
        let (acted, step_s) = py.detach(|| {
            let mut actor = self.actor()?;
            let t0 = std::time::Instant::now();
            let acted = actor.act(seen);
            PyResult::Ok((acted, t0.elapsed().as_secs_f64()))
        })?;
        let j = &acted.step.judged;
        Ok((
            acted.step.action[0],
            acted.step.action[1],
            j.status().to_string(),
            j.verified(),
            j.time_s,
            acted.step.fallback,
            step_s,
        ))
    }

    /// Back to the start of an episode: the initial critic, no warm start.
    fn reset(&self) -> PyResult<()> {
        let fresh = Actor::new(&self.cfg).map_err(raise)?;
        // a poisoned lock is cleared by a fresh actor
        let mut a = self.actor.lock().unwrap_or_else(|p| {
            self.actor.clear_poison();
            p.into_inner()
        });
        *a = fresh;
        Ok(())
    }

    /// The critic's weights now (RQL/SQL; empty for MPC).
    fn critic_weights(&self) -> PyResult<Vec<f64>> {
        Ok(self
            .actor()?
            .critic_weights()
            .map(<[f64]>::to_vec)
            .unwrap_or_default())
    }

    /// Steps taken since the start.
    fn steps(&self) -> PyResult<usize> {
        Ok(self.actor()?.steps())
    }
}

/// What a plant's step returns: (observation, reward, terminated, truncated, true state,
/// physical action).
type Transition = ([f64; 3], f64, bool, bool, [f64; 3], [f64; 2]);

/// The model plant of an episode (exact unicycle step, seeded measurement noise, the actuator),
/// in the goal frame, with the episode's running cost: the core of `TurtleBot3-v0`.
#[pyclass]
struct Plant {
    cfg: EpisodeConfig,
    plant: ModelPlant,
    k: usize,
}

#[pymethods]
impl Plant {
    /// A plant at the start of an episode of the settings in `config` (JSON). With `bound`, the
    /// observation bound of an environment made earlier, an episode that could leave it (a
    /// reset's start or goal farther apart) is refused ([`mpcrl::gym::check_reach`]).
    #[new]
    #[pyo3(signature = (config, bound = None))]
    fn new(config: &str, bound: Option<f64>) -> PyResult<Self> {
        let cfg = episode_config("TurtleBot3-v0", config)?;
        if let Some(b) = bound {
            mpcrl::gym::check_reach("TurtleBot3-v0", &cfg, b).map_err(input)?;
        }
        let plant = ModelPlant::with_actuator(cfg.start, cfg.noise_std, cfg.actuator(), cfg.seed);
        Ok(Plant { cfg, plant, k: 0 })
    }

    /// How far from the goal an episode of these settings can get [m]: the observation
    /// space's bound ([`mpcrl::gym::reach`]).
    fn reach(&self) -> f64 {
        mpcrl::gym::reach(&self.cfg)
    }

    /// The observed pose in the goal frame (noisy when the settings ask for noise), its heading
    /// held in [−π, π] against round-off (the observation space's closed ends).
    fn observe(&mut self) -> [f64; 3] {
        let mut o = to_goal_frame(self.plant.observe(), self.cfg.goal);
        o[2] = o[2].clamp(-std::f64::consts::PI, std::f64::consts::PI);
        o
    }

    /// The true pose in the goal frame.
    fn state(&self) -> [f64; 3] {
        to_goal_frame(self.plant.pose(), self.cfg.goal)
    }

    /// Applies `action` for one control period. With `normalized`, the action is in the box
    /// [−1, 1]² and scaled by the profile's limits; otherwise it is physical (v [m/s], ω [rad/s]).
    /// Returns (the observation after the step, reward = −ρ(state, action)·δ from the true state
    /// before it, whether the true state after it is within the stabilisation tolerances,
    /// whether the episode's duration is reached, the true state after it, the physical action).
    /// A non-finite action, or one outside its box, is refused by name and never reaches the plant
    /// ([`mpcrl::gym::check_action`]).
    #[pyo3(signature = (action, normalized = false))]
    fn step(&mut self, action: Vec<f64>, normalized: bool) -> PyResult<Transition> {
        let u = mpcrl::gym::check_action("TurtleBot3-v0", &action, self.cfg.profile, normalized)
            .map_err(input)?;
        if self.k >= self.cfg.steps {
            return Err(InputError::new_err(
                "TurtleBot3-v0: step: the episode's duration is reached (the last step returned \
                 truncated): call reset()",
            ));
        }
        let truth = to_goal_frame(self.plant.pose(), self.cfg.goal);
        let rho = mpcrl::cost::running_cost(&self.cfg.weights, &mpcrl::cost::chi(truth, u));
        self.plant.apply(u, self.cfg.dt);
        self.k += 1;
        let after = to_goal_frame(self.plant.pose(), self.cfg.goal);
        Ok((
            self.observe(),
            -rho * self.cfg.dt,
            mpcrl::episode::within_tolerance(&after),
            self.k >= self.cfg.steps,
            after,
            u,
        ))
    }

    /// The profile's limits (v_max [m/s], ω_max [rad/s]).
    fn limits(&self) -> (f64, f64) {
        let l = self.cfg.profile.limits();
        (l.v_max, l.omega_max)
    }

    /// The settings' weights, control period, steps and goal.
    fn settings(&self) -> (Vec<f64>, f64, usize, Vec<f64>) {
        (
            self.cfg.weights.to_vec(),
            self.cfg.dt,
            self.cfg.steps,
            self.cfg.goal.to_vec(),
        )
    }
}

/// A logged recording stepped as an environment (the core of `TurtleBot3Replay-v0`): the
/// settings checked as an episode file's, the logged poses in the goal frame, the end of the
/// log `truncated` and no step past it ([`mpcrl::gym::Replay`]).
#[pyclass]
struct Replay {
    replay: mpcrl::gym::Replay,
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
        let set = mpcrl::gym::ReplaySettings::validate(
            "TurtleBot3Replay-v0",
            &goal,
            &weights,
            dt,
            profile,
        )
        .map_err(input)?;
        let replay = py
            .detach(|| mpcrl::gym::Replay::load(Path::new(&path), set))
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

/// A report folder (or its report.json) read by the CLI's reader, every check passed
/// ([`mpcrl::report::io::read_set`]: the manifest, special files and sizes, the schema version,
/// reports/schema.json, unique groups): (report.json's text, whether the folder is sealed by a
/// manifest, the tidy tables present as name → path).
#[pyfunction]
fn read_report(
    py: Python<'_>,
    path: String,
) -> PyResult<(String, bool, std::collections::BTreeMap<String, String>)> {
    let set = py
        .detach(|| mpcrl::report::io::read_set(Path::new(&path)))
        .map_err(input)?;
    let tables = set
        .tables
        .into_iter()
        .map(|(k, p)| (k, p.display().to_string()))
        .collect();
    Ok((set.json.to_string(), set.sealed, tables))
}

/// Checks a report folder against its manifest as every reader does; true when sealed, false
/// when it has none.
#[pyfunction]
fn check_manifest(py: Python<'_>, folder: String) -> PyResult<bool> {
    let state = py
        .detach(|| mpcrl::report::manifest::verify(Path::new(&folder)))
        .map_err(input)?;
    Ok(matches!(
        state,
        mpcrl::report::manifest::SetState::Sealed(_)
    ))
}

/// The registered backends' names.
#[pyfunction]
fn backends() -> Vec<String> {
    BackendKind::all()
        .into_iter()
        .map(|k| k.name().to_string())
        .collect()
}

/// The module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("InputError", m.py().get_type::<InputError>())?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(backends, m)?)?;
    m.add_class::<Controller>()?;
    m.add_class::<Plant>()?;
    m.add_class::<Replay>()?;
    m.add_function(wrap_pyfunction!(read_report, m)?)?;
    m.add_function(wrap_pyfunction!(check_manifest, m)?)?;
    Ok(())
}
