//! Replaying logged states: every backend solves the actor problem at the identical sequence of
//! logged states (a [`ReplayPlant`]), each warm-started from its own previous solution shifted by
//! one stage, as in closed loop. The critic of RQL/SQL stays fixed during a replay so that all
//! backends face the same problems; the controller's action is recorded beside the logged command.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{BackendKind, BackendSettings};
use serde::{Deserialize, Serialize};

use crate::accuracy::{self, ColdSolve, EqualAccuracy};
use crate::actor::Controller;
use crate::cost::{Critic, Features, CHI};
use crate::dataset::{prepare, Cleaning, Finding, Format, PrepareOptions};
use crate::environment::FileDigest;
use crate::error::HarnessError;
use crate::input::{read_json, InputError};
use crate::model::{to_goal_frame, Pose, Profile};
use crate::plant::{Plant, ReplayPlant};
use crate::problem;
use crate::runner::{actor_spec, gap, SolveCounts, SolveRecord, Stepper, StepperOptions};
use crate::stats::{median, Latency};

#[cfg(test)]
mod tests;

/// Where the goal frame of a replay sits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Goal {
    /// The recording's last pose.
    Final,
    /// A given pose, world (odometry) frame.
    Pose(Pose),
}

/// Replay settings.
#[derive(Clone, Debug)]
pub struct ReplayConfig {
    /// Controller.
    pub controller: Controller,
    /// Backends, each solving every state.
    pub backends: Vec<BackendKind>,
    /// Number of actions N.
    pub horizon_steps: usize,
    /// Controller period; the recording is resampled to it [s].
    pub dt: f64,
    /// Euler prediction step [s].
    pub pred_step: f64,
    /// diag R.
    pub weights: [f64; CHI],
    /// Discount.
    pub gamma: f64,
    /// Limits.
    pub profile: Profile,
    /// Goal.
    pub goal: Goal,
    /// Critic for RQL/SQL (default Q̂ = ρ in quadratic features).
    pub critic: Option<Critic>,
    /// Reading and cleaning.
    pub prepare: PrepareOptions,
    /// Replay at most this many states (None: all).
    pub max_steps: Option<usize>,
    /// Backend settings (a backend without an entry uses its defaults).
    pub settings: Vec<BackendSettings>,
    /// The harness's relative stationarity tolerance.
    pub tol: f64,
    /// Faults injected into every backend's results (testing the harness).
    pub faults: Option<mpcrl_solvers::Faults>,
    /// Every how many states each backend also solves cold with its objective traced, for the
    /// comparison at equal accuracy (0: none).
    pub cold_every: usize,
}

/// One backend at one state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BackendStep {
    /// The solve (its fields written beside the others).
    #[serde(flatten)]
    pub solve: SolveRecord,
    /// First action [v, ω].
    pub action: [f64; 2],
    /// (J − J_best) / max(1, |J_best|) over the backends at this state.
    #[serde(with = "crate::nonfinite")]
    pub gap: f64,
}

/// One replayed state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayStep {
    /// Time [s] in the resampled recording.
    pub t: f64,
    /// State in the goal frame.
    pub state: Pose,
    /// The logged command at this time, when the recording has one.
    pub logged_cmd: Option<[f64; 2]>,
    /// Per backend.
    pub backends: BTreeMap<BackendKind, BackendStep>,
}

/// Per-backend summary of a replay.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BackendSummary {
    /// How the backend honoured the bounds.
    pub bounds_handling: String,
    /// Solve times.
    pub latency_s: Latency,
    /// Claimed statuses, verified and failed solves.
    pub solves: SolveCounts,
    /// Mean of the per-state objective gap to the best backend.
    #[serde(with = "crate::nonfinite")]
    pub gap_mean: f64,
    /// Median gap.
    #[serde(with = "crate::nonfinite")]
    pub gap_median: f64,
    /// Largest gap.
    #[serde(with = "crate::nonfinite")]
    pub gap_max: f64,
    /// States at which this backend had the best objective (ties count for each).
    pub best_count: usize,
    /// Mean objective.
    #[serde(with = "crate::nonfinite")]
    pub objective_mean: f64,
}

/// The dataset side of a replay.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayDataset {
    /// Source.
    pub source: String,
    /// Format.
    pub format: Format,
    /// Samples as read.
    pub samples: usize,
    /// States replayed (after resampling, cleaning and `max_steps`).
    pub states: usize,
    /// Resampling period [s].
    pub dt: f64,
    /// Heading derived from the path.
    pub heading_derived: bool,
    /// Quality findings of the recording.
    pub findings: Vec<Finding>,
    /// What cleaning did.
    pub cleaning: Cleaning,
    /// Goal pose used (world frame).
    pub goal: Pose,
    /// The sha256 of the bytes read.
    pub digest: FileDigest,
}

/// A replay's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayResult {
    /// Dataset.
    pub dataset: ReplayDataset,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// Prediction step.
    pub pred_step: f64,
    /// Profile.
    pub profile: Profile,
    /// Per backend.
    pub summary: BTreeMap<BackendKind, BackendSummary>,
    /// Per state.
    pub steps: Vec<ReplayStep>,
    /// The comparison at equal accuracy over the cold re-solves (None: `cold_every` 0).
    pub accuracy: Option<EqualAccuracy>,
}

/// Reads a critic file (the output of `mpcrl critic fit`: `features` and `theta`).
pub fn load_critic(path: &Path) -> Result<Critic, InputError> {
    #[derive(Deserialize)]
    struct Raw {
        features: Option<String>,
        theta: Option<Vec<f64>>,
    }
    let p = path.display().to_string();
    let raw: Raw = read_json(path)?;
    let features: Features = raw
        .features
        .as_deref()
        .ok_or_else(|| InputError::field(&p, "features", "missing"))?
        .parse()
        .map_err(|e: String| InputError::field(&p, "features", e))?;
    let theta = raw
        .theta
        .ok_or_else(|| InputError::field(&p, "theta", "missing"))?;
    if theta.len() != features.len() {
        return Err(InputError::field(
            &p,
            "theta",
            format!("expected {} numbers, got {}", features.len(), theta.len()),
        ));
    }
    if let Some(i) = theta.iter().position(|v| !crate::input::in_range(*v)) {
        return Err(InputError::field(
            &p,
            format!("theta[{i}]"),
            crate::input::out_of_range(theta[i]),
        ));
    }
    Ok(Critic { features, theta })
}

/// The comparison at equal accuracy of the cold solves of every `cold_every`-th state (None
/// without any).
fn cold_accuracy(
    cfg: &ReplayConfig,
    cold: &[BTreeMap<BackendKind, ColdSolve>],
) -> Option<EqualAccuracy> {
    (!cold.is_empty()).then(|| {
        let reps = accuracy::representative(cold.len());
        accuracy::compare(
            format!("replay_{}_n{}", cfg.controller, cfg.horizon_steps),
            format!(
                "replay {} N = {} (cold solves of every {}-th state)",
                cfg.controller, cfg.horizon_steps, cfg.cold_every
            ),
            cold,
            None,
            cfg.dt,
            &reps,
        )
    })
}

/// One step per replayed pose, its state in the goal frame, no backend solved yet.
fn initial_steps(
    poses: &[[f64; 3]],
    times: &[f64],
    cmds: &[Option<[f64; 2]>],
    goal: [f64; 3],
) -> Vec<ReplayStep> {
    (0..poses.len())
        .map(|k| ReplayStep {
            t: times[k],
            state: to_goal_frame(poses[k], goal),
            logged_cmd: cmds[k],
            backends: BTreeMap::new(),
        })
        .collect()
}

/// Replays the recording at `path`.
pub fn run(path: &Path, cfg: &ReplayConfig) -> Result<ReplayResult, HarnessError> {
    let digest = crate::dataset::digest(path)?;
    let prep = prepare(path, &cfg.prepare, cfg.dt)?;
    let (mut poses, times, cmds, starts) = flatten(&prep);
    if let Some(m) = cfg.max_steps {
        poses.truncate(m);
    }
    let p = path.display().to_string();
    if poses.is_empty() {
        return Err(InputError::File {
            path: p,
            msg: "no states to replay".into(),
        }
        .into());
    }
    let goal = match cfg.goal {
        Goal::Final => *poses.last().expect("non-empty"),
        Goal::Pose(g) => g,
    };
    let spec = actor_spec(
        cfg.controller,
        cfg.horizon_steps,
        cfg.pred_step,
        cfg.weights,
        cfg.gamma,
        cfg.profile,
        cfg.critic.clone(),
    );
    let mut steps = initial_steps(&poses, &times, &cmds, goal);
    let mut handling = BTreeMap::new();
    let mut counts: BTreeMap<BackendKind, SolveCounts> = BTreeMap::new();
    let cold_states: Vec<usize> = if cfg.cold_every == 0 {
        Vec::new()
    } else {
        (0..steps.len()).step_by(cfg.cold_every).collect()
    };
    let mut cold: Vec<BTreeMap<BackendKind, ColdSolve>> = vec![BTreeMap::new(); cold_states.len()];
    for &kind in &cfg.backends {
        let (h, c) = replay_backend(
            kind,
            cfg,
            &spec,
            &poses,
            &starts,
            goal,
            &mut steps,
            &cold_states,
            &mut cold,
        )?;
        handling.insert(kind, h);
        counts.insert(kind, c);
    }
    let accuracy = cold_accuracy(cfg, &cold);
    set_gaps(&mut steps);
    let summary = summarise(&steps, handling, counts);
    Ok(ReplayResult {
        dataset: ReplayDataset {
            source: prep.raw.source.clone(),
            format: prep.format,
            samples: prep.raw.len(),
            states: steps.len(),
            dt: cfg.dt,
            heading_derived: prep.raw.heading_derived,
            findings: prep.findings,
            cleaning: prep.cleaning,
            goal,
            digest,
        },
        controller: cfg.controller,
        horizon_steps: cfg.horizon_steps,
        pred_step: cfg.pred_step,
        profile: cfg.profile,
        summary,
        steps,
        accuracy,
    })
}

/// The prepared segments as one list: poses, times, logged commands (finite ones), and the
/// first state of each segment (warm starts reset there).
#[allow(clippy::type_complexity)]
fn flatten(
    prep: &crate::dataset::Prepared,
) -> (Vec<Pose>, Vec<f64>, Vec<Option<[f64; 2]>>, Vec<usize>) {
    let mut poses: Vec<Pose> = Vec::new();
    let mut cmds: Vec<Option<[f64; 2]>> = Vec::new();
    let mut times = Vec::new();
    let mut starts = vec![0usize]; // first state of each segment: warm starts reset there
    for seg in &prep.segments {
        if !poses.is_empty() {
            starts.push(poses.len());
        }
        for k in 0..seg.len() {
            poses.push(seg.pose(k));
            times.push(seg.t[k]);
            cmds.push(
                seg.cmd
                    .as_ref()
                    .map(|c| c[k])
                    .filter(|c| c[0].is_finite() && c[1].is_finite()),
            );
        }
    }
    (poses, times, cmds, starts)
}

/// One backend over every replayed state (and the cold solves of `cold_states`): its bounds
/// text and its counts.
#[allow(clippy::too_many_arguments)]
fn replay_backend(
    kind: BackendKind,
    cfg: &ReplayConfig,
    spec: &crate::actor::ActorSpec,
    poses: &[Pose],
    starts: &[usize],
    goal: Pose,
    steps: &mut [ReplayStep],
    cold_states: &[usize],
    cold: &mut [BTreeMap<BackendKind, ColdSolve>],
) -> Result<(String, SolveCounts), HarnessError> {
    let settings = cfg
        .settings
        .iter()
        .find(|s| s.kind() == kind)
        .cloned()
        .unwrap_or_else(|| BackendSettings::default_for(kind));
    let opts = StepperOptions {
        settings,
        faults: cfg.faults.clone(),
        deadline: None,
        tol: cfg.tol,
        deadline_fallback: false,
    };
    let mut stepper = Stepper::new(spec.clone(), &opts)?;
    let handling = stepper.bounds_handling().to_string();
    let mut plant = ReplayPlant::new(poses.to_vec());
    let mut c = SolveCounts::default();
    for (k, step) in steps.iter_mut().enumerate() {
        HarnessError::check_interrupt()?;
        if starts.binary_search(&k).is_ok() {
            stepper.reset_warm_start();
        }
        let st = stepper.step(to_goal_frame(plant.observe(), goal));
        let j = &st.judged;
        c.add(j);
        step.backends.insert(
            kind,
            BackendStep {
                solve: SolveRecord::of(j),
                action: st.action,
                gap: f64::NAN,
            },
        );
        if let Ok(i) = cold_states.binary_search(&k) {
            let (judged, trace) = stepper.traced_cold(step.state);
            cold[i].insert(kind, ColdSolve { judged, trace });
        }
        plant.apply(st.action, cfg.dt);
    }
    Ok((handling, c))
}

/// The gap of each backend to the best at each state.
fn set_gaps(steps: &mut [ReplayStep]) {
    for step in steps.iter_mut() {
        let best = step
            .backends
            .values()
            .map(|b| b.solve.objective)
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        for b in step.backends.values_mut() {
            b.gap = gap(b.solve.objective, best);
        }
    }
}

/// Per backend: latency, verdicts, gaps.
fn summarise(
    steps: &[ReplayStep],
    handling: BTreeMap<BackendKind, String>,
    mut counts: BTreeMap<BackendKind, SolveCounts>,
) -> BTreeMap<BackendKind, BackendSummary> {
    let mut summary = BTreeMap::new();
    for (name, h) in handling {
        let col: Vec<&BackendStep> = steps.iter().map(|s| &s.backends[&name]).collect();
        let times: Vec<f64> = col.iter().map(|b| b.solve.solve_time_s).collect();
        let gaps: Vec<f64> = col.iter().map(|b| b.gap).collect();
        let finite: Vec<f64> = col
            .iter()
            .map(|b| b.solve.objective)
            .filter(|v| v.is_finite())
            .collect();
        summary.insert(
            name,
            BackendSummary {
                bounds_handling: h,
                latency_s: Latency::of(&times),
                solves: counts.remove(&name).unwrap_or_default(),
                gap_mean: gaps.iter().sum::<f64>() / gaps.len() as f64,
                gap_median: median(&gaps),
                gap_max: gaps.iter().copied().fold(0.0, f64::max),
                best_count: gaps.iter().filter(|g| **g <= 1e-9).count(),
                objective_mean: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
            },
        );
    }
    summary
}

/// Parses `final` or `X,Y,THETA`.
pub fn parse_goal(s: &str) -> Result<Goal, String> {
    if s == "final" {
        return Ok(Goal::Final);
    }
    let v = crate::input::numbers(s)?;
    let pose = problem::pose("command line", "goal", Some(&v)).map_err(|e| e.to_string())?;
    Ok(Goal::Pose(pose))
}
