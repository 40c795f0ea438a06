//! Running a plan: episodes in parallel (resumed from their files), then probes and replays.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use rayon::prelude::*;

use super::plan::{plan, Planned};
use super::probes::{learned_critic, probes};
use crate::accuracy::EqualAccuracy;
use crate::actor::Controller;
use crate::config::ExperimentConfig;
use crate::cost::Critic;
use crate::environment::{FileDigest, Provenance};
use crate::episode;
use crate::error::HarnessError;
use crate::progress::Progress;
use crate::replay::{self, Goal, ReplayConfig};
use crate::results::{CriticMode, EpisodeFile, RunCounts, RunData};

fn episode_path(out: &Path, id: &str) -> PathBuf {
    out.join("episodes").join(format!("{id}.json"))
}

/// Why an episode's file could not be reused.
enum NotReused {
    /// No file (a fresh run computes it).
    Missing,
    /// A file that is not this episode: unreadable, corrupt, another id or other settings.
    Unusable(String),
    /// This episode's file, edited after it was written or with impossible figures
    /// ([`EpisodeFile::check`]): refused, never recomputed over.
    Forged(String),
}

fn reuse(out: &Path, p: &Planned) -> Result<EpisodeFile, NotReused> {
    let path = episode_path(out, &p.id);
    if !path.exists() {
        return Err(NotReused::Missing);
    }
    let bad = |m: String| NotReused::Unusable(format!("{}: {m}", path.display()));
    let text = crate::io::read_text_input(&path, crate::results::MAX_EPISODE_FILE)
        .map_err(|e| bad(e.to_string()))?;
    let f: EpisodeFile =
        serde_json::from_str(&text).map_err(|e| bad(format!("not an episode file: {e}")))?;
    if f.id != p.id {
        return Err(bad(format!("holds episode `{}`, not `{}`", f.id, p.id)));
    }
    if f.result.config != p.cfg {
        return Err(bad(
            "its settings differ from the experiment's (another config or version)".into(),
        ));
    }
    if let Some(c) = &f.result.critic {
        if c.features != p.cfg.critic_features || c.theta.len() != c.features.len() {
            return Err(bad(format!(
                "its critic has {} weights, not the {} of `{}` features",
                c.theta.len(),
                p.cfg.critic_features.len(),
                p.cfg.critic_features.name()
            )));
        }
    }
    f.check()
        .map_err(|m| NotReused::Forged(format!("{}: {m}", path.display())))?;
    Ok(f)
}

fn execute(
    list: &[Planned],
    opts: &RunOptions,
    bar: &dyn Progress,
    counts: &mut RunCounts,
) -> Result<Vec<EpisodeFile>, HarnessError> {
    let (out, jobs, reuse_only) = (opts.out.as_path(), opts.jobs, opts.reuse_only);
    let experiment_sha256 = opts.experiment_digest.as_ref().map(|d| d.sha256.as_str());
    if reuse_only {
        let files = reuse_all(list, out, bar)?;
        counts.reused += files.len();
        return Ok(files);
    }
    let computed = AtomicUsize::new(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| HarnessError::Internal {
            what: "thread pool".into(),
            msg: e.to_string(),
        })?;
    let results: Vec<Result<EpisodeFile, HarnessError>> = pool.install(|| {
        list.par_iter()
            .map(|p| reuse_or_compute(p, out, experiment_sha256, bar, &computed))
            .collect()
    });
    let c = computed.into_inner();
    counts.computed += c;
    counts.reused += list.len() - c;
    results.into_iter().collect()
}

/// Every episode of `list` read back from its file, none computed: an error naming each one
/// that cannot be reused.
fn reuse_all(
    list: &[Planned],
    out: &Path,
    bar: &dyn Progress,
) -> Result<Vec<EpisodeFile>, HarnessError> {
    // nothing is computed: every episode must come from its file, each failure named
    let mut problems = Vec::new();
    let mut files = Vec::with_capacity(list.len());
    for p in list {
        HarnessError::check_interrupt()?;
        match reuse(out, p) {
            Ok(f) => files.push(f),
            Err(NotReused::Missing) => {
                problems.push(format!("{}: missing", episode_path(out, &p.id).display()))
            }
            Err(NotReused::Unusable(m) | NotReused::Forged(m)) => problems.push(m),
        }
        bar.advance(1);
    }
    if !problems.is_empty() {
        let n = problems.len();
        problems.truncate(40);
        return Err(HarnessError::Input(crate::input::InputError::File {
            path: out.join("episodes").display().to_string(),
            msg: format!(
                "{n} of {} planned episodes cannot be reused (merge computes none; `--compute-missing` runs them):\n  {}{}",
                list.len(),
                problems.join("\n  "),
                if n > 40 { format!("\n  … and {} more", n - 40) } else { String::new() }
            ),
        }));
    }
    Ok(files)
}

/// The episode `p`: reused from its file when it can be, otherwise run and written (counted in
/// `computed`); a forged file is refused.
fn reuse_or_compute(
    p: &Planned,
    out: &Path,
    experiment_sha256: Option<&str>,
    bar: &dyn Progress,
    computed: &AtomicUsize,
) -> Result<EpisodeFile, HarnessError> {
    match reuse(out, p) {
        Ok(f) => {
            bar.advance(1);
            return Ok(f);
        }
        Err(NotReused::Forged(m)) => {
            return Err(HarnessError::Input(crate::input::InputError::File {
                path: episode_path(out, &p.id).display().to_string(),
                msg: format!("refused for resume: {m}"),
            }))
        }
        Err(_) => {}
    }
    HarnessError::check_interrupt()?;
    let result = episode::run(&p.cfg)?;
    let mut f = EpisodeFile {
        id: p.id.clone(),
        start: p.start,
        run: p.run,
        horizon_s: p.horizon_s,
        mode: p.mode,
        episode: p.episode,
        result,
        experiment_sha256: None,
        sha256: None,
    };
    f.seal(experiment_sha256);
    let path = episode_path(out, &p.id);
    let text = serde_json::to_vec(&f).map_err(|e| HarnessError::Internal {
        what: path.display().to_string(),
        msg: e.to_string(),
    })?;
    crate::io::write_atomic(&path, &text).map_err(|e| HarnessError::io(path.display(), e))?;
    computed.fetch_add(1, Ordering::Relaxed);
    bar.advance(1);
    Ok(f)
}

/// The final critic of the episode of `p`'s controller, backend, horizon and start that `pick`
/// selects (the warm-up a pre-trained episode starts from, or the previous episode of a chain).
fn final_critic(
    episodes: &[EpisodeFile],
    p: &Planned,
    pick: impl Fn(&EpisodeFile) -> bool,
) -> Option<Critic> {
    episodes
        .iter()
        .find(|e| {
            e.result.config.controller == p.controller
                && e.result.config.backend == p.backend
                && e.horizon_s == p.horizon_s
                && e.start == p.start
                && pick(e)
        })
        .and_then(|e| e.result.critic.as_ref())
        .map(|s| Critic {
            features: s.features,
            theta: s.theta.clone(),
        })
}

/// Options of a run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Parallel episodes.
    pub jobs: usize,
    /// Where progress goes ([`crate::progress::silent`]: nowhere).
    pub progress: Arc<dyn Progress>,
    /// Where the config came from (for errors and the report).
    pub origin: String,
    /// Run only shard `i` of `n` (0-based): every n-th episode, plus the warm-ups its pre-trained
    /// episodes need; no probes, replays or report (`mpcrl report merge` makes those).
    pub shard: Option<(usize, usize)>,
    /// The digest of the experiment file (or of the embedded text).
    pub experiment_digest: Option<FileDigest>,
    /// Compute no episode: each must be read back from its file, and every one that cannot be
    /// (missing, unreadable, corrupt, other settings) is named in the error (`report merge`).
    pub reuse_only: bool,
}

/// Runs the experiment (resuming from the episode files in `opts.out`).
pub fn run(c: &ExperimentConfig, opts: &RunOptions) -> Result<RunData, HarnessError> {
    // only what a finished mpcrl process left: other shards may be writing here
    crate::io::remove_stale_temporaries(&opts.out.join("episodes"));
    crate::io::remove_stale_temporaries(&opts.out);
    let (mut p1, mut p2) = plan(c, &opts.origin)?;
    let mut chains = super::plan::plan_learning(c, &opts.origin)?;
    if opts.shard.is_some() && !chains.is_empty() {
        return Err(HarnessError::Input(crate::input::InputError::field(
            &opts.origin,
            "learning_episodes",
            "a run with learning chains cannot be sharded (each episode continues the previous one's critic); run it whole",
        )));
    }
    if let Some(shard) = opts.shard {
        (p1, p2) = shard_of(p1, p2, shard);
    }
    let replay_units = c
        .replay
        .as_ref()
        .map_or(0, |r| r.controllers.len() * r.horizons_s.len());
    let bar = opts.progress.as_ref();
    bar.begin(
        (p1.len() + p2.len() + chains.iter().map(Vec::len).sum::<usize>() + replay_units) as u64,
    );
    bar.phase("episodes");
    let mut counts = RunCounts {
        total: p1.len() + p2.len() + chains.iter().map(Vec::len).sum::<usize>(),
        ..RunCounts::default()
    };
    let mut episodes = execute(&p1, opts, bar, &mut counts)?;
    run_chains(&mut chains, &mut episodes, opts, bar, &mut counts)?;
    // pre-trained critics: the warm-up's final weights
    for p in p2.iter_mut() {
        let warm = final_critic(&episodes, p, |e| e.mode == CriticMode::Warmup);
        p.cfg.critic_initial = warm;
    }
    episodes.extend(execute(&p2, opts, bar, &mut counts)?);
    let mut provenance = Provenance {
        experiment: opts.experiment_digest.clone(),
        ..Provenance::default()
    };
    if opts.shard.is_some() {
        bar.end();
        return Ok(RunData {
            config: c.clone(),
            episodes,
            probes: BTreeMap::new(),
            replays: Vec::new(),
            accuracy: Vec::new(),
            provenance,
            counts,
            live: None,
        });
    }
    bar.phase("probes and replays");
    let (probes, mut accuracy) = probes(c, &episodes)?;
    let replays = run_replays(c, opts, &episodes, bar, &mut provenance, &mut accuracy)?;
    bar.end();
    Ok(RunData {
        config: c.clone(),
        episodes,
        probes,
        replays,
        accuracy,
        provenance,
        counts,
        live: None,
    })
}

/// Runs the learning chains after `episodes`, appending theirs: episode j of a chain starts
/// from the critic episode j − 1 ended with.
fn run_chains(
    chains: &mut [Vec<Planned>],
    episodes: &mut Vec<EpisodeFile>,
    opts: &RunOptions,
    bar: &dyn Progress,
    counts: &mut RunCounts,
) -> Result<(), HarnessError> {
    // learning chains: episode j starts from the critic episode j − 1 of its chain ended with
    for list in chains.iter_mut() {
        for p in list.iter_mut() {
            if !p.controller.uses_critic() {
                continue;
            }
            let prev = final_critic(episodes, p, |e| {
                e.episode + 1 == p.episode && e.mode == p.mode && e.run == p.run
            });
            p.cfg.critic_initial = prev;
        }
        let done = execute(list, opts, bar, counts)?;
        episodes.extend(done);
    }
    Ok(())
}

/// The episodes of shard `i` of `n`: every n-th pre-trained episode, every n-th of the rest,
/// and the warm-ups its pre-trained episodes need.
fn shard_of(
    p1: Vec<Planned>,
    p2: Vec<Planned>,
    (i, n): (usize, usize),
) -> (Vec<Planned>, Vec<Planned>) {
    let p2: Vec<Planned> = p2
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
    let p1 = p1
        .into_iter()
        .enumerate()
        .filter(|(k, w)| k % n == i || needed(w))
        .map(|(_, p)| p)
        .collect();
    (p1, p2)
}

/// The replay section: every controller × horizon over the dataset, all backends at each state.
fn run_replays(
    c: &ExperimentConfig,
    opts: &RunOptions,
    episodes: &[EpisodeFile],
    bar: &dyn Progress,
    provenance: &mut Provenance,
    accuracy: &mut Vec<EqualAccuracy>,
) -> Result<Vec<(Controller, f64, replay::ReplayResult)>, HarnessError> {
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
                    critic: learned_critic(episodes, controller, h, c.backends[0]),
                    prepare: Default::default(),
                    max_steps: None,
                    settings: c
                        .backends
                        .iter()
                        .map(|&k| c.backend_settings(k))
                        .collect::<Result<_, _>>()?,
                    tol: c.stationarity_tol(),
                    cold_every: c.probe_every,
                    faults: None,
                };
                let res = replay::run(Path::new(&r.dataset), &cfg)?;
                if !provenance.datasets.contains(&res.dataset.digest) {
                    provenance.datasets.push(res.dataset.digest.clone());
                }
                if let Some(a) = &res.accuracy {
                    accuracy.push(a.clone());
                }
                replays.push((controller, h, res));
                bar.advance(1);
            }
        }
    }
    Ok(replays)
}
