//! `mpcrl._core`: the Rust side of the Python package. Settings cross the boundary as JSON text
//! (the fields of an episode file, the problem-file form), numbers as floats; the Python layer
//! (`python/mpcrl/`) makes numpy arrays, the Gymnasium environment and the frames. Every error is
//! the harness's own message, raised as `mpcrl.InputError` (a `ValueError`), `FileNotFoundError`
//! or `RuntimeError`; no entry point unwraps.

mod env;

use std::path::Path;
use std::sync::{Mutex, MutexGuard};

use mpcrl::episode::{Actor, EpisodeConfig, RawEpisode};
use mpcrl::error::{HarnessError, InputError as BadInput};
use mpcrl::model::Pose;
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

pub(crate) fn input(e: BadInput) -> PyErr {
    raise(HarnessError::Input(e))
}

/// An episode's settings from the JSON text of its fields (those of an episode file); `origin`
/// names them in errors.
pub(crate) fn episode_config(origin: &str, json: &str) -> PyResult<EpisodeConfig> {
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

/// The most threads a batch may use.
const MAX_THREADS: usize = 1024;

/// A pool of `threads` worker threads (None: one per core).
fn pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    if let Some(t) = threads {
        if t == 0 || t > MAX_THREADS {
            return Err(InputError::new_err(format!(
                "threads: must be from 1 to {MAX_THREADS}, got {t}"
            )));
        }
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| PyRuntimeError::new_err(format!("threads: {e}")))
}

/// Solves the problems `texts` (JSON texts of the problem-file form) with `backend`, each once
/// from its warm start (`warm_starts[i]`, default zeros), judged at `tol`, on `threads` worker
/// threads with the GIL released; returns each solve's JSON (that of `mpcrl solve --json`), in
/// order. The first bad problem refuses the batch, named `problems[i]`.
#[pyfunction]
#[pyo3(signature = (backend, tol, texts, warm_starts=None, threads=None))]
fn solve_batch(
    py: Python<'_>,
    backend: &str,
    tol: f64,
    texts: Vec<String>,
    warm_starts: Option<Vec<Option<Vec<f64>>>>,
    threads: Option<usize>,
) -> PyResult<Vec<String>> {
    use rayon::prelude::*;
    let kind = self::backend(backend)?;
    if let Err(e) = mpcrl::solvers::stationarity::check_tol(tol) {
        return Err(InputError::new_err(format!("tol: {e}")));
    }
    let starts = warm_starts.unwrap_or_else(|| vec![None; texts.len()]);
    if starts.len() != texts.len() {
        return Err(InputError::new_err(format!(
            "warm_starts: {} for {} problems",
            starts.len(),
            texts.len()
        )));
    }
    let pool = pool(threads)?;
    let out: Result<Vec<String>, HarnessError> = py.detach(|| {
        pool.install(|| {
            texts
                .par_iter()
                .zip(starts.into_par_iter())
                .enumerate()
                .map(|(i, (t, x0))| {
                    let origin = format!("problems[{i}]");
                    let r = mpcrl::solve::solve_text(&origin, t, kind, 1, x0, tol)?;
                    serde_json::to_string(&r).map_err(|e| HarnessError::Internal {
                        what: origin,
                        msg: e.to_string(),
                    })
                })
                .collect()
        })
    });
    out.map_err(raise)
}

/// The actor of an episode as a stateful controller: `act(obs)` solves from an observation in
/// the goal frame (warm-started by shifting; RQL/SQL learn their critic online), exactly as
/// `mpcrl episode` does at each step. It may be used from any thread: one lock serialises the
/// calls, which the GIL does not hold while solving.
#[pyclass]
struct Controller {
    cfg: EpisodeConfig,
    actor: Mutex<Actor>,
    /// The actors of `act_batch`, one per observation of the batch (made at its first call).
    batch: Mutex<Vec<Actor>>,
}

/// What one act returns: (v, ω, claimed status, verified, solve time [s], fallback, the whole
/// step's time in Rust [s]).
type Acted = (f64, f64, String, bool, f64, bool, f64);

/// One step of `actor` from `seen`, timed.
fn act_once(actor: &mut Actor, seen: Pose) -> Acted {
    let t0 = std::time::Instant::now();
    let acted = actor.act(seen);
    let step_s = t0.elapsed().as_secs_f64();
    let j = &acted.step.judged;
    (
        acted.step.action[0],
        acted.step.action[1],
        j.status().to_string(),
        j.verified(),
        j.time_s,
        acted.step.fallback,
        step_s,
    )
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
        Ok(Controller {
            cfg,
            actor,
            batch: Mutex::new(Vec::new()),
        })
    }

    /// The action for the observation `obs` ([x, y, θ] in the goal frame) and what the solve
    /// was: (v, ω, claimed status, verified, solve time [s], fallback, the whole step's time in
    /// Rust [s]: solve, verification, critic update and the warm start's shift).
    fn act(&self, py: Python<'_>, obs: Vec<f64>) -> PyResult<Acted> {
        let seen: Pose = finite("obs", &obs)?;
        py.detach(|| {
            let mut actor = self.actor()?;
            Ok(act_once(&mut actor, seen))
        })
    }

    /// The actions for a batch of observations (`obs` flat, three per observation), each from
    /// its own actor of these settings, as many controllers would act one by one (made at the
    /// first call, each warm-started from its own previous solve and learning its own critic),
    /// on `threads` worker threads with the GIL released.
    #[pyo3(signature = (obs, threads = None))]
    fn act_batch(
        &self,
        py: Python<'_>,
        obs: Vec<f64>,
        threads: Option<usize>,
    ) -> PyResult<Vec<Acted>> {
        use rayon::prelude::*;
        if obs.is_empty() || !obs.len().is_multiple_of(3) {
            return Err(InputError::new_err(format!(
                "obs: must be one or more observations [x, y, θ], got {} numbers",
                obs.len()
            )));
        }
        let seen: Vec<Pose> = obs
            .chunks(3)
            .enumerate()
            .map(|(i, o)| finite(&format!("obs[{i}]"), o))
            .collect::<PyResult<_>>()?;
        let pool = pool(threads)?;
        let mut batch = self.batch.lock().map_err(|_| {
            PyRuntimeError::new_err(
                "Controller: an earlier batch failed half-way; call reset() or make a new Controller",
            )
        })?;
        if batch.is_empty() {
            *batch = (0..seen.len())
                .map(|_| Actor::new(&self.cfg))
                .collect::<Result<_, _>>()
                .map_err(raise)?;
        } else if batch.len() != seen.len() {
            return Err(InputError::new_err(format!(
                "obs: {} observations for a batch of {} (reset() starts a batch of another size)",
                seen.len(),
                batch.len()
            )));
        }
        let actors = &mut *batch;
        Ok(py.detach(|| {
            pool.install(|| {
                actors
                    .par_iter_mut()
                    .zip(seen.into_par_iter())
                    .map(|(a, o)| act_once(a, o))
                    .collect()
            })
        }))
    }

    /// Back to the start of an episode: the initial critic, no warm start; the batch's actors
    /// are dropped (the next `act_batch` makes a batch of its size).
    fn reset(&self) -> PyResult<()> {
        let fresh = Actor::new(&self.cfg).map_err(raise)?;
        // a poisoned lock is cleared by a fresh actor
        let mut a = self.actor.lock().unwrap_or_else(|p| {
            self.actor.clear_poison();
            p.into_inner()
        });
        *a = fresh;
        let mut b = self.batch.lock().unwrap_or_else(|p| {
            self.batch.clear_poison();
            p.into_inner()
        });
        b.clear();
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

/// One offline episode: (source, observations 3(T+1), normalised actions 2T, rewards T,
/// terminations T, truncations T).
type OfflineEpisode = (String, Vec<f64>, Vec<f64>, Vec<f64>, Vec<bool>, Vec<bool>);

/// The offline-RL episodes of the recordings `paths` (`default`: the embedded one) or, with
/// `run`, of a run's episode files, under the settings (goal, weights, dt, profile), as
/// [`mpcrl::offline`] makes them: (episodes, the sources' (path, sha256, bytes), actions
/// clipped into the box, samples skipped).
#[pyfunction]
#[pyo3(signature = (paths, run, dt, goal, weights, profile))]
#[allow(clippy::type_complexity)]
fn offline_episodes(
    py: Python<'_>,
    paths: Vec<String>,
    run: Option<String>,
    dt: f64,
    goal: Vec<f64>,
    weights: Vec<f64>,
    profile: &str,
) -> PyResult<(
    Vec<OfflineEpisode>,
    Vec<(String, String, u64)>,
    usize,
    usize,
)> {
    let set = mpcrl::episode::env::ReplaySettings::validate("export", &goal, &weights, dt, profile)
        .map_err(input)?;
    let off = py
        .detach(|| match &run {
            Some(dir) => mpcrl::offline::from_run(Path::new(dir), &set),
            None => {
                let ps: Vec<&Path> = paths.iter().map(Path::new).collect();
                mpcrl::offline::from_recordings(&ps, &set)
            }
        })
        .map_err(input)?;
    let episodes = off
        .episodes
        .into_iter()
        .map(|e| {
            (
                e.source,
                e.observations.concat(),
                e.actions.concat(),
                e.rewards,
                e.terminations,
                e.truncations,
            )
        })
        .collect();
    let sources = off
        .sources
        .into_iter()
        .map(|d| (d.path, d.sha256, d.bytes))
        .collect();
    Ok((episodes, sources, off.clipped, off.skipped))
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

/// The physical action [v, ω] of `action` under the profile's limits: the one action check of
/// the environments ([`mpcrl::episode::env::check_action`]): two finite numbers inside [−1, 1]² when
/// `normalized` (then scaled), else inside the profile's box; the error names the action.
#[pyfunction]
#[pyo3(signature = (action, profile, normalized))]
fn physical_action(action: Vec<f64>, profile: &str, normalized: bool) -> PyResult<[f64; 2]> {
    let p: mpcrl::model::Profile = profile
        .parse()
        .map_err(|e: String| InputError::new_err(format!("profile: {e}")))?;
    mpcrl::episode::env::check_action(env::ENV, &action, p, normalized).map_err(input)
}

/// The warning of a report folder with no manifest, as the CLI words it
/// ([`mpcrl::report::manifest::unsealed_warning`]).
#[pyfunction]
fn unsealed_warning(folder: String) -> String {
    mpcrl::report::manifest::unsealed_warning(Path::new(&folder))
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
    m.add_function(wrap_pyfunction!(solve_batch, m)?)?;
    m.add_function(wrap_pyfunction!(offline_episodes, m)?)?;
    m.add_function(wrap_pyfunction!(backends, m)?)?;
    m.add_class::<Controller>()?;
    m.add_class::<env::Plant>()?;
    m.add_class::<env::PlantBatch>()?;
    m.add_class::<env::Replay>()?;
    m.add_function(wrap_pyfunction!(read_report, m)?)?;
    m.add_function(wrap_pyfunction!(check_manifest, m)?)?;
    m.add_function(wrap_pyfunction!(physical_action, m)?)?;
    m.add_function(wrap_pyfunction!(unsealed_warning, m)?)?;
    Ok(())
}
