//! Offline-RL episodes with the fields of a Minari dataset (observations, actions, rewards,
//! terminations, truncations) from recordings and from a run's episode files, as the
//! environment `TurtleBot3-v0` defines them: observations are poses in the goal frame, actions
//! are [v, ω] as a share of the profile's box (the environment's normalised actions), rewards are
//! −ρ(pose, action)·δ, a step is terminated when the pose after it is within the stabilisation
//! tolerances, and the last step of every episode is truncated (the end of the log, or of the
//! episode's duration). A gap in time, or a sample with no logged command, ends an episode: the
//! next one starts after it, and nothing is bridged.

use std::path::Path;

use crate::cost::{chi, running_cost};
use crate::environment::FileDigest;
use crate::episode::env::ReplaySettings;
use crate::episode::within_tolerance;
use crate::input::InputError;
use crate::model::{to_goal_frame, Pose, Profile};
use crate::results::EpisodeFile;

/// One episode: T steps, T + 1 observations.
#[derive(Clone, Debug, PartialEq)]
pub struct OfflineEpisode {
    /// Where it came from (the file, and the sample or step it starts at).
    pub source: String,
    /// Poses in the goal frame, T + 1 (the first before any step).
    pub observations: Vec<Pose>,
    /// Normalised actions (v / v_max, ω / ω_max), T, each inside [−1, 1]².
    pub actions: Vec<[f64; 2]>,
    /// −ρ·δ, T.
    pub rewards: Vec<f64>,
    /// The pose after the step within the stabilisation tolerances, T.
    pub terminations: Vec<bool>,
    /// The last step only, T.
    pub truncations: Vec<bool>,
}

/// What an export read: its episodes, the digests of the files they came from, and the logged
/// commands outside the profile's box that were clipped into it (the environment takes none).
#[derive(Clone, Debug, Default)]
pub struct Offline {
    /// Episodes, in the order of their sources.
    pub episodes: Vec<OfflineEpisode>,
    /// The sources' digests.
    pub sources: Vec<FileDigest>,
    /// Actions clipped into the box.
    pub clipped: usize,
    /// Samples left out: no logged command, or a segment shorter than two samples.
    pub skipped: usize,
}

/// The normalised action of a physical `u` under `profile`, clipped into [−1, 1]² (and whether it
/// had to be).
fn normalise(u: [f64; 2], profile: Profile) -> ([f64; 2], bool) {
    let l = profile.limits();
    let a = [u[0] / l.v_max, u[1] / l.omega_max];
    let c = [a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)];
    (c, c != a)
}

/// The episode of the poses `obs` (T + 1) and physical actions `u` (T).
fn episode(
    source: String,
    obs: Vec<Pose>,
    u: &[[f64; 2]],
    s: &ReplaySettings,
) -> (OfflineEpisode, usize) {
    let l = s.profile.limits();
    let mut clipped = 0;
    let mut actions = Vec::with_capacity(u.len());
    let mut rewards = Vec::with_capacity(u.len());
    for (k, &uk) in u.iter().enumerate() {
        let (a, c) = normalise(uk, s.profile);
        clipped += usize::from(c);
        // the reward of the action the environment would apply
        let applied = [a[0] * l.v_max, a[1] * l.omega_max];
        rewards.push(-running_cost(&s.weights, &chi(obs[k], applied)) * s.dt);
        actions.push(a);
    }
    let t = u.len();
    let ep = OfflineEpisode {
        source,
        terminations: obs[1..].iter().map(within_tolerance).collect(),
        truncations: (0..t).map(|k| k + 1 == t).collect(),
        observations: obs,
        actions,
        rewards,
    };
    (ep, clipped)
}

/// The digest of a recording (the embedded one by its bytes).
fn digest(path: &Path) -> Result<FileDigest, InputError> {
    match crate::dataset::embedded(path) {
        Some(text) => Ok(crate::environment::digest_bytes(
            "embedded:datasets/sim-default/states.csv",
            text.as_bytes(),
        )),
        None => crate::environment::digest_path(path),
    }
}

/// The episodes of the recordings at `paths` (`default`: the embedded one) resampled to the
/// settings' period and split at gaps: each run of samples with a logged command makes one
/// episode (a sample with none ends it; a recording with no commands at all gives none).
pub fn from_recordings(paths: &[&Path], s: &ReplaySettings) -> Result<Offline, InputError> {
    let mut out = Offline::default();
    let opts = crate::dataset::PrepareOptions {
        split_at_gaps: true,
        ..Default::default()
    };
    for path in paths {
        let prepared = crate::dataset::prepare(path, &opts, s.dt)?;
        out.sources.push(digest(path)?);
        for (j, tr) in prepared.segments.iter().enumerate() {
            let Some(cmd) = &tr.cmd else {
                out.skipped += tr.len();
                continue;
            };
            let pose = |i: usize| to_goal_frame([tr.x[i], tr.y[i], tr.yaw[i]], s.goal);
            let mut k = 0;
            while k < tr.len() {
                // the run of steps k..end whose command is logged, each with a next pose
                let start = k;
                while k + 1 < tr.len() && cmd[k].iter().all(|c| c.is_finite()) {
                    k += 1;
                }
                if k > start {
                    let obs = (start..=k).map(pose).collect();
                    let source = format!("{} (segment {j}, sample {start})", path.display());
                    let (ep, c) = episode(source, obs, &cmd[start..k], s);
                    out.clipped += c;
                    out.episodes.push(ep);
                } else {
                    out.skipped += 1;
                }
                k += 1;
            }
        }
    }
    Ok(out)
}

/// The episodes of the run in `dir` (its `episodes/*.json`, each checked as resume and merge
/// check it), under the settings' profile: the true states the records keep as observations
/// (an episode file keeps no noisy observation), the applied actions, −ρ·δ of the records.
/// Episodes of another profile or period are refused, naming the file.
pub fn from_run(dir: &Path, s: &ReplaySettings) -> Result<Offline, InputError> {
    crate::report::manifest::verify(dir)?;
    let folder = dir.join("episodes");
    let err = |p: &Path, msg: String| InputError::File {
        path: p.display().to_string(),
        msg,
    };
    let mut files: Vec<_> = std::fs::read_dir(&folder)
        .map_err(|e| err(&folder, format!("no episode files here: {e}")))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(err(&folder, "no episode files here".into()));
    }
    let mut out = Offline::default();
    for p in &files {
        crate::io::check_input(p, crate::results::MAX_EPISODE_FILE)
            .map_err(|e| err(p, e.to_string()))?;
        let f: EpisodeFile = crate::input::read_json(p)?;
        f.check().map_err(|m| err(p, m))?;
        let c = &f.result.config;
        if c.profile != s.profile || c.dt != s.dt || c.weights != s.weights || c.goal != s.goal {
            return Err(err(
                p,
                format!(
                    "its episode ran with profile {}, dt {} s, weights {:?}, goal {:?}, not the \
                     export's {}, {} s, {:?}, {:?}: export it with its own settings",
                    c.profile, c.dt, c.weights, c.goal, s.profile, s.dt, s.weights, s.goal
                ),
            ));
        }
        let r = &f.result.records;
        if r.is_empty() {
            return Err(err(
                p,
                "its records were not kept (streamed with --records)".into(),
            ));
        }
        let mut obs: Vec<Pose> = r.iter().map(|x| x.state).collect();
        obs.push(f.result.final_state);
        let u: Vec<[f64; 2]> = r.iter().map(|x| x.action).collect();
        let (mut ep, c) = episode(p.display().to_string(), obs, &u, s);
        // the harness's own running cost of each step, as its accumulated cost sums it
        for (rw, x) in ep.rewards.iter_mut().zip(r) {
            *rw = -x.stage_cost * s.dt;
        }
        out.clipped += c;
        out.episodes.push(ep);
        out.sources.push(crate::environment::digest_path(p)?);
    }
    Ok(out)
}
