//! The paper's protocol as one command: controllers × backends × horizons × starts × runs on the
//! model plant, RQL/SQL with an online and a pre-trained critic, objective-gap probes on common
//! states, and a replay section over the embedded dataset.
//!
//! Every finished episode is written to `<out>/episodes/<id>.json` at once (through a temporary
//! file and a rename), so a run that is killed leaves only whole files; running it again reuses
//! every episode whose stored settings equal the planned ones and computes only the rest.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use mpcrl_solvers::{
    make_backend, BackendKind, BackendSettings, LbfgsSettings, NelderMeadSettings, Nlp, SqpSettings,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::actor::{ActorProblem, ActorSpec, Controller};
use crate::cost::{Critic, Features};
use crate::episode::{self, EpisodeConfig, EpisodeResult, RawEpisode};
use crate::model::{to_goal_frame, Profile};
use crate::problem::InputError;
use crate::replay::{self, Goal, ReplayConfig};

/// The default experiment, compiled in (`experiments/paper.toml`).
pub const PAPER_TOML: &str = include_str!("../experiments/paper.toml");

/// The replay section of an experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplaySection {
    /// Dataset path, or `default` (embedded).
    pub dataset: String,
    /// Goal pose, or absent for the recording's last pose.
    pub goal: Option<Vec<f64>>,
    /// Controllers.
    pub controllers: Vec<Controller>,
    /// Horizons [s].
    pub horizons_s: Vec<f64>,
}

/// An experiment as written in TOML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name: the report goes to `reports/<name>/` by default.
    pub name: String,
    /// Controllers.
    pub controllers: Vec<Controller>,
    /// Backends.
    pub backends: Vec<BackendKind>,
    /// Horizons in seconds (N = horizon / pred_step).
    pub horizons_s: Vec<f64>,
    /// Euler prediction step [s].
    pub pred_step: f64,
    /// Control period [s].
    pub dt: f64,
    /// Episode length [s].
    pub duration: f64,
    /// Goal pose.
    pub goal: Vec<f64>,
    /// Start poses.
    pub starts: Vec<Vec<f64>>,
    /// Seeded runs per start.
    pub runs: usize,
    /// Base seed.
    pub seed: u64,
    /// Measurement noise [m, rad].
    pub noise_std: Vec<f64>,
    /// Actuator time constant [s].
    pub actuator_lag: f64,
    /// Running-cost weights.
    pub weights: Vec<f64>,
    /// Discount.
    pub gamma: f64,
    /// Robot limits.
    pub profile: Profile,
    /// Critic buffer M.
    pub critic_buffer: usize,
    /// Critic features.
    pub critic_features: Features,
    /// Critic ridge.
    pub critic_ridge: f64,
    /// Backends on which RQL/SQL also run with a critic pre-trained on earlier episodes.
    #[serde(default)]
    pub pretrained_backends: Vec<BackendKind>,
    /// Every how many steps of run 0 a state is re-solved by every backend (0: no probes).
    #[serde(default)]
    pub probe_every: usize,
    /// SQP settings.
    #[serde(default)]
    pub sqp: Option<SqpSettings>,
    /// L-BFGS settings.
    #[serde(default)]
    pub lbfgs: Option<LbfgsSettings>,
    /// Nelder–Mead settings.
    #[serde(default, rename = "nelder-mead")]
    pub nelder_mead: Option<NelderMeadSettings>,
    /// PANOC settings.
    #[serde(default)]
    pub panoc: Option<mpcrl_solvers::PanocSettings>,
    /// Real-time-iteration settings.
    #[serde(default, rename = "sqp-rti")]
    pub sqp_rti: Option<SqpSettings>,
    /// Replay section.
    #[serde(default)]
    pub replay: Option<ReplaySection>,
    /// Wall-time limit of each actor solve [s] (default none).
    #[serde(default)]
    pub deadline: Option<f64>,
    /// Largest accepted |ϑᵢ| of a critic update (default 1e6).
    #[serde(default)]
    pub critic_max_weight: Option<f64>,
    /// Faults injected into every backend's results (for testing the harness).
    #[serde(default)]
    pub faults: Option<mpcrl_solvers::Faults>,
}

impl ExperimentConfig {
    /// Parses TOML text; `origin` names the source in errors.
    pub fn parse(origin: &str, text: &str) -> Result<Self, InputError> {
        let c: ExperimentConfig = toml::from_str(text).map_err(|e| InputError::Syntax {
            path: origin.to_string(),
            msg: e.to_string(),
        })?;
        c.check(origin)?;
        Ok(c)
    }

    /// Reads a TOML file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Io {
            path: p.clone(),
            source,
        })?;
        Self::parse(&p, &text)
    }

    fn check(&self, origin: &str) -> Result<(), InputError> {
        let err = |f: &str, m: &str| Err(InputError::field(origin, f, m));
        if self.name.is_empty() || self.name.contains(['/', '\\']) || self.name.starts_with('.') {
            return err("name", "must be a plain folder name");
        }
        for (f, empty) in [
            ("controllers", self.controllers.is_empty()),
            ("backends", self.backends.is_empty()),
            ("horizons_s", self.horizons_s.is_empty()),
            ("starts", self.starts.is_empty()),
        ] {
            if empty {
                return err(f, "must not be empty");
            }
        }
        if self.runs == 0 {
            return err("runs", "must be at least 1");
        }
        if let Some(b) = self
            .pretrained_backends
            .iter()
            .find(|b| !self.backends.contains(b))
        {
            return Err(InputError::field(
                origin,
                "pretrained_backends",
                format!("`{b}` is not among `backends`"),
            ));
        }
        for s in [
            &self.sqp.clone().map(BackendSettings::Sqp),
            &self.lbfgs.clone().map(BackendSettings::Lbfgs),
            &self.nelder_mead.clone().map(BackendSettings::NelderMead),
            &self.panoc.clone().map(BackendSettings::Panoc),
            &self.sqp_rti.clone().map(BackendSettings::SqpRti),
        ]
        .into_iter()
        .flatten()
        {
            make_backend(s)
                .map_err(|e| InputError::field(origin, s.kind().name(), e.to_string()))?;
        }
        // every planned episode validates as an episode would
        for (i, _) in self.starts.iter().enumerate() {
            for &h in &self.horizons_s {
                self.episode_raw(Controller::Mpc, self.backends[0], h, i, 0)
                    .validate(origin)?;
            }
        }
        Ok(())
    }

    /// Settings of a backend as configured.
    pub fn backend_settings(&self, kind: BackendKind) -> BackendSettings {
        match kind {
            BackendKind::Sqp => BackendSettings::Sqp(self.sqp.clone().unwrap_or_default()),
            BackendKind::Lbfgs => BackendSettings::Lbfgs(self.lbfgs.clone().unwrap_or_default()),
            BackendKind::NelderMead => {
                BackendSettings::NelderMead(self.nelder_mead.clone().unwrap_or_default())
            }
            BackendKind::Panoc => BackendSettings::Panoc(self.panoc.clone().unwrap_or_default()),
            BackendKind::SqpRti => self.sqp_rti.clone().map_or_else(
                || BackendSettings::default_for(kind),
                BackendSettings::SqpRti,
            ),
        }
    }

    fn episode_raw(
        &self,
        controller: Controller,
        backend: BackendKind,
        horizon_s: f64,
        start: usize,
        seed: u64,
    ) -> RawEpisode {
        RawEpisode {
            controller: Some(controller),
            backend: Some(backend),
            horizon: Some(horizon_s),
            dt: Some(self.dt),
            pred_step: Some(self.pred_step),
            weights: Some(self.weights.clone()),
            gamma: Some(self.gamma),
            start: Some(self.starts[start].clone()),
            goal: Some(self.goal.clone()),
            duration: Some(self.duration),
            profile: Some(self.profile),
            seed: Some(seed),
            noise_std: Some(self.noise_std.clone()),
            actuator_lag: Some(self.actuator_lag),
            critic_buffer: Some(self.critic_buffer),
            critic_features: Some(self.critic_features),
            critic_ridge: Some(self.critic_ridge),
            deadline: self.deadline,
            critic_max_weight: self.critic_max_weight,
            faults: self.faults.clone(),
            ..RawEpisode::default()
        }
    }
}

/// How the critic of an episode starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CriticMode {
    /// MPC: no critic.
    None,
    /// Learned online only, from Q̂ = ρ.
    Online,
    /// Started from the final weights of a warm-up episode (another seed, same start).
    Pretrained,
    /// A warm-up episode (its critic pre-trains the `pretrained` episodes).
    Warmup,
}

impl CriticMode {
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            CriticMode::None => "none",
            CriticMode::Online => "online",
            CriticMode::Pretrained => "pretrained",
            CriticMode::Warmup => "warmup",
        }
    }
}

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
    /// Settings (for `pretrained`, filled once the warm-up is done).
    pub cfg: EpisodeConfig,
}

/// A stored episode file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeFile {
    /// Id.
    pub id: String,
    /// Start index.
    pub start: usize,
    /// Run index.
    pub run: usize,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Critic mode.
    pub mode: CriticMode,
    /// The result (its `config` is compared on resume).
    pub result: EpisodeResult,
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
) -> Result<Planned, InputError> {
    let seed = match mode {
        CriticMode::Warmup => c.seed + 1_000_000 + start as u64 * 1000,
        _ => c.seed + start as u64 * 1000 + run as u64,
    };
    let mut cfg = c
        .episode_raw(controller, backend, h, start, seed)
        .validate(origin)?;
    cfg.backend_settings = Some(c.backend_settings(backend));
    let id = match mode {
        CriticMode::Warmup => format!(
            "{}-{}-h{:.0}ms-s{start}-warmup",
            controller.name(),
            backend.name(),
            h * 1000.0
        ),
        _ => format!(
            "{}-{}-h{:.0}ms-s{start}-r{run}-{}",
            controller.name(),
            backend.name(),
            h * 1000.0,
            mode.name()
        ),
    };
    Ok(Planned {
        id,
        controller,
        backend,
        horizon_s: h,
        start,
        run,
        mode,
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
                            c, origin, controller, backend, h, start, run, mode,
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
                            )?);
                        }
                    }
                }
            }
        }
    }
    Ok((p1, p2))
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunCounts {
    /// Episodes planned.
    pub total: usize,
    /// Computed in this invocation.
    pub computed: usize,
    /// Reused from earlier files.
    pub reused: usize,
}

fn episode_path(out: &Path, id: &str) -> PathBuf {
    out.join("episodes").join(format!("{id}.json"))
}

fn reuse(out: &Path, p: &Planned) -> Option<EpisodeFile> {
    let text = std::fs::read_to_string(episode_path(out, &p.id)).ok()?;
    let f: EpisodeFile = serde_json::from_str(&text).ok()?;
    (f.id == p.id && f.result.config == p.cfg).then_some(f)
}

fn execute(
    out: &Path,
    list: &[Planned],
    jobs: usize,
    bar: &ProgressBar,
    counts: &mut RunCounts,
) -> Result<Vec<EpisodeFile>, InputError> {
    let computed = AtomicUsize::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| InputError::File {
            path: "thread pool".into(),
            msg: e.to_string(),
        })?;
    let results: Vec<Result<EpisodeFile, InputError>> = pool.install(|| {
        list.par_iter()
            .map(|p| {
                if let Some(f) = reuse(out, p) {
                    bar.inc(1);
                    return Ok(f);
                }
                let result = episode::run(&p.cfg)?;
                let f = EpisodeFile {
                    id: p.id.clone(),
                    start: p.start,
                    run: p.run,
                    horizon_s: p.horizon_s,
                    mode: p.mode,
                    result,
                };
                let path = episode_path(out, &p.id);
                let text = serde_json::to_vec(&f).map_err(|e| InputError::File {
                    path: path.display().to_string(),
                    msg: e.to_string(),
                })?;
                crate::report::write_atomic(&path, &text).map_err(|source| InputError::Io {
                    path: path.display().to_string(),
                    source,
                })?;
                computed.fetch_add(1, Ordering::Relaxed);
                bar.inc(1);
                Ok(f)
            })
            .collect()
    });
    let c = computed.into_inner();
    counts.computed += c;
    counts.reused += list.len() - c;
    results.into_iter().collect()
}

/// Objective gaps on common states: every `probe_every`-th state of run 0 of the first
/// backend's episodes, solved cold (from zero) by every backend.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProbeGaps {
    /// Probe states.
    pub probes: usize,
    /// Mean relative gap (J − J_best)/max(1, |J_best|).
    pub mean: f64,
    /// Median gap.
    pub median: f64,
    /// Largest gap.
    pub max: f64,
    /// Probes at which this backend was best (within 1e-9).
    pub best: usize,
}

fn probes(
    c: &ExperimentConfig,
    episodes: &[EpisodeFile],
) -> BTreeMap<(Controller, String, CriticMode, BackendKind), ProbeGaps> {
    let mut out = BTreeMap::new();
    if c.probe_every == 0 {
        return out;
    }
    let reference = c.backends[0];
    let mut gaps: BTreeMap<(Controller, String, CriticMode, BackendKind), Vec<f64>> =
        BTreeMap::new();
    let mut backends: Vec<_> = c
        .backends
        .iter()
        .map(|&k| (k, make_backend(&c.backend_settings(k)).expect("validated")))
        .collect();
    for e in episodes.iter().filter(|e| {
        e.run == 0 && e.result.config.backend == reference && e.mode != CriticMode::Warmup
    }) {
        let cfg = &e.result.config;
        let critic = e.result.critic.as_ref().map(|s| Critic {
            features: s.features,
            theta: s.theta.clone(),
        });
        let spec = ActorSpec {
            controller: cfg.controller,
            horizon_steps: cfg.horizon_steps,
            pred_step: cfg.pred_step,
            weights: cfg.weights,
            gamma: cfg.gamma,
            limits: cfg.profile.limits(),
            critic,
        };
        let mut problem = ActorProblem::new(spec, [0.0; 3]);
        let x0 = vec![0.0; problem.dim()];
        let mut x = vec![0.0; problem.dim()];
        for r in e.result.records.iter().step_by(c.probe_every) {
            problem.set_state(r.state);
            let objs: Vec<f64> = backends
                .iter_mut()
                .map(|(_, b)| {
                    b.solve(&problem, &x0, &mut x)
                        .map_or(f64::NAN, |s| s.objective)
                })
                .collect();
            let best = objs
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min);
            for ((k, _), o) in backends.iter().zip(&objs) {
                let g = if o.is_finite() {
                    (o - best) / best.abs().max(1.0)
                } else {
                    f64::INFINITY
                };
                gaps.entry((cfg.controller, format!("{:.3}", e.horizon_s), e.mode, *k))
                    .or_default()
                    .push(g);
            }
        }
    }
    for (key, g) in gaps {
        let finite: Vec<f64> = g.iter().copied().filter(|v| v.is_finite()).collect();
        out.insert(
            key,
            ProbeGaps {
                probes: g.len(),
                mean: g.iter().sum::<f64>() / g.len() as f64,
                median: crate::stats::median(&g),
                max: finite
                    .iter()
                    .copied()
                    .fold(0.0, f64::max)
                    .max(if finite.len() < g.len() {
                        f64::INFINITY
                    } else {
                        0.0
                    }),
                best: g.iter().filter(|v| **v <= 1e-9).count(),
            },
        );
    }
    out
}

/// The mean final critic of the online episodes of `controller` at horizon `h` on `backend` (the
/// critic the replay section uses, so that its RQL/SQL problems are not just MPC's).
fn learned_critic(
    episodes: &[EpisodeFile],
    controller: Controller,
    h: f64,
    backend: BackendKind,
) -> Option<Critic> {
    let eps: Vec<_> = episodes
        .iter()
        .filter(|e| {
            e.mode == CriticMode::Online
                && e.result.config.controller == controller
                && e.result.config.backend == backend
                && (e.horizon_s - h).abs() < 1e-9
        })
        .filter_map(|e| e.result.critic.as_ref())
        .collect();
    let first = eps.first()?;
    let mut theta = vec![0.0; first.theta.len()];
    for s in &eps {
        for (t, v) in theta.iter_mut().zip(&s.theta) {
            *t += v / eps.len() as f64;
        }
    }
    Some(Critic {
        features: first.features,
        theta,
    })
}

/// Options of a run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Parallel episodes.
    pub jobs: usize,
    /// No progress bar.
    pub quiet: bool,
    /// Where the config came from (for errors and the report).
    pub origin: String,
    /// Run only shard `i` of `n` (0-based): every n-th episode, plus the warm-ups its pre-trained
    /// episodes need; no probes, replays or report (`mpcrl report merge` makes those).
    pub shard: Option<(usize, usize)>,
}

/// Everything a run produced, before aggregation.
pub struct RunData {
    /// Config.
    pub config: ExperimentConfig,
    /// Episodes (warm-ups included).
    pub episodes: Vec<EpisodeFile>,
    /// Probe gaps.
    pub probes: BTreeMap<(Controller, String, CriticMode, BackendKind), ProbeGaps>,
    /// Replays (controller, horizon, result).
    pub replays: Vec<(Controller, f64, replay::ReplayResult)>,
    /// Counts.
    pub counts: RunCounts,
}

/// Removes temporary files a killed run left in `dir` (`write_atomic` names them `.tmp…`).
fn remove_stale_temporaries(dir: &Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(".tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Runs the experiment (resuming from the episode files in `opts.out`).
pub fn run(c: &ExperimentConfig, opts: &RunOptions) -> Result<RunData, InputError> {
    remove_stale_temporaries(&opts.out.join("episodes"));
    remove_stale_temporaries(&opts.out);
    let (mut p1, mut p2) = plan(c, &opts.origin)?;
    if let Some((i, n)) = opts.shard {
        p2 = p2
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % n == i)
            .map(|(_, p)| p)
            .collect();
        let needed = |w: &Planned| {
            w.mode == CriticMode::Warmup
                && p2.iter().any(|p| {
                    p.controller == w.controller
                        && p.backend == w.backend
                        && p.horizon_s == w.horizon_s
                        && p.start == w.start
                })
        };
        p1 = p1
            .into_iter()
            .enumerate()
            .filter(|(k, w)| k % n == i || needed(w))
            .map(|(_, p)| p)
            .collect();
    }
    let replay_units = c
        .replay
        .as_ref()
        .map_or(0, |r| r.controllers.len() * r.horizons_s.len());
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((p1.len() + p2.len() + replay_units) as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg} (eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message("episodes");
    let mut counts = RunCounts {
        total: p1.len() + p2.len(),
        ..RunCounts::default()
    };
    let mut episodes = execute(&opts.out, &p1, opts.jobs, &bar, &mut counts)?;
    // pre-trained critics: the warm-up's final weights
    for p in p2.iter_mut() {
        let warm = episodes
            .iter()
            .find(|e| {
                e.mode == CriticMode::Warmup
                    && e.result.config.controller == p.controller
                    && e.result.config.backend == p.backend
                    && e.horizon_s == p.horizon_s
                    && e.start == p.start
            })
            .and_then(|e| e.result.critic.as_ref())
            .map(|s| Critic {
                features: s.features,
                theta: s.theta.clone(),
            });
        p.cfg.critic_initial = warm;
    }
    episodes.extend(execute(&opts.out, &p2, opts.jobs, &bar, &mut counts)?);
    if opts.shard.is_some() {
        bar.finish_and_clear();
        return Ok(RunData {
            config: c.clone(),
            episodes,
            probes: BTreeMap::new(),
            replays: Vec::new(),
            counts,
        });
    }
    bar.set_message("probes and replays");
    let probes = probes(c, &episodes);
    let mut replays = Vec::new();
    if let Some(r) = &c.replay {
        let goal = match &r.goal {
            Some(g) => Goal::Pose(crate::problem::pose(&opts.origin, "replay.goal", Some(g))?),
            None => Goal::Final,
        };
        for &controller in &r.controllers {
            for &h in &r.horizons_s {
                let n = crate::problem::horizon_steps(&opts.origin, None, Some(h), c.pred_step)?;
                let cfg = ReplayConfig {
                    controller,
                    backends: c.backends.clone(),
                    horizon_steps: n,
                    dt: c.dt,
                    pred_step: c.pred_step,
                    weights: episodes[0].result.config.weights,
                    gamma: c.gamma,
                    profile: c.profile,
                    goal,
                    critic: learned_critic(&episodes, controller, h, c.backends[0]),
                    prepare: Default::default(),
                    max_steps: None,
                    settings: c.backends.iter().map(|&k| c.backend_settings(k)).collect(),
                };
                replays.push((controller, h, replay::run(Path::new(&r.dataset), &cfg)?));
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    let _ = to_goal_frame;
    Ok(RunData {
        config: c.clone(),
        episodes,
        probes,
        replays,
        counts,
    })
}
