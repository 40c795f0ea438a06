//! One call per job of `mpcrl run` and `mpcrl report merge` ([`execute`]): the output folder's
//! lock, the refusal to write over inputs, the shards' manifests and their merge, the baseline and
//! its settings' differences, the run, the report. The CLI parses and renders the [`Outcome`];
//! what the library has to say meanwhile goes through the [`Progress`] observer's notes.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::config::{ExperimentConfig, PAPER_TOML};
use crate::environment::FileDigest;
use crate::error::HarnessError;
use crate::input::InputError;
use crate::output::{Baseline, WrittenReport};
use crate::progress::Progress;
use crate::results::RunCounts;

/// What to run.
#[derive(Clone, Debug)]
pub enum Job {
    /// The whole experiment and its report.
    Run,
    /// Only shard `i` of `n` (0-based): its episodes and its manifest.
    Shard {
        /// The shard (0-based).
        i: usize,
        /// Of how many.
        n: usize,
    },
    /// `report merge`: the shards' episode files merged, then the report.
    Merge {
        /// The shards' output folders.
        shards: Vec<PathBuf>,
        /// Compute planned episodes no shard holds (else: an error naming each).
        compute_missing: bool,
    },
}

/// How to run a [`Job`].
#[derive(Clone, Debug)]
pub struct JobOptions {
    /// The experiment file (None: the embedded paper protocol).
    pub config: Option<PathBuf>,
    /// Output folder (None: reports/<name>).
    pub out: Option<PathBuf>,
    /// Parallel episodes.
    pub jobs: usize,
    /// The observer of the run (and of its notes).
    pub progress: Arc<dyn Progress>,
    /// The job.
    pub job: Job,
}

/// What a job did.
pub enum Outcome {
    /// A shard's episodes are written.
    Shard {
        /// The shard (0-based) of `n`.
        i: usize,
        /// Of how many.
        n: usize,
        /// Episodes the shard holds.
        episodes: usize,
        /// Computed and reused.
        counts: RunCounts,
        /// Where they are.
        dir: PathBuf,
    },
    /// The report is written.
    Report {
        /// The report, its summary and figures.
        written: Box<WrittenReport>,
        /// Its folder.
        out: PathBuf,
    },
}

/// A shard's manifest, `OUT/shards/I-of-N.json`: which experiment it ran.
#[derive(serde::Serialize, serde::Deserialize)]
struct ShardManifest {
    shard: [usize; 2],
    experiment: String,
    origin: String,
    sha256: String,
}

/// The name of the embedded experiment in messages and provenance.
const EMBEDDED: &str = "experiments/paper.toml (embedded)";

/// The experiment at `config` (None: the embedded paper protocol), where it came from, and its
/// digest.
pub fn experiment_source(
    config: Option<&Path>,
) -> Result<(ExperimentConfig, String, FileDigest), InputError> {
    match config {
        Some(p) => ExperimentConfig::source(Some(p)),
        None => Ok((
            ExperimentConfig::parse(EMBEDDED, PAPER_TOML)?,
            EMBEDDED.to_string(),
            crate::environment::digest_bytes(
                &format!("embedded:{EMBEDDED}"),
                PAPER_TOML.as_bytes(),
            ),
        )),
    }
}

/// A refusal before any work, its message whole.
fn refused(msg: String) -> HarnessError {
    HarnessError::Refused { msg }
}

/// Runs the job: locks the output folder (and, for a merge, every shard folder), refuses to
/// write over an input, checks and merges the shards, resolves the baseline before the first
/// episode, runs the experiment, and writes a shard's manifest or the report.
pub fn execute(o: &JobOptions) -> Result<Outcome, HarnessError> {
    let (cfg, origin, digest) = experiment_source(o.config.as_deref())?;
    let config = o.config.as_deref();
    let out = o
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports").join(&cfg.name));
    refuse_outputs_over_inputs(&out, config, &cfg)?;
    let shard = match o.job {
        Job::Shard { i, n } => Some((i, n)),
        _ => None,
    };
    // held to the end: no second run, merge or the same shard writes here meanwhile
    let what = match &o.job {
        Job::Shard { i, n } => format!("run --shard {}/{n}", i + 1),
        Job::Merge { .. } => "report merge".into(),
        Job::Run => "run".into(),
    };
    let _lock = crate::lock::take(&out, &what, shard, &|l| o.progress.note(l))?;
    let _shard_locks = match &o.job {
        Job::Merge { shards, .. } => {
            merge(shards, &out, &origin, &digest.sha256, o.progress.as_ref())?
        }
        _ => Vec::new(),
    };
    // the baseline is resolved before the first episode: a misspelt file is refused now, naming
    // the field, not after every episode has run
    if let Some(spec) = &cfg.baseline {
        check_baseline(spec, config)?;
    }
    let data = super::run(
        &cfg,
        &super::RunOptions {
            out: out.clone(),
            jobs: o.jobs,
            progress: o.progress.clone(),
            origin,
            shard,
            experiment_digest: Some(digest.clone()),
            reuse_only: matches!(
                &o.job,
                Job::Merge {
                    compute_missing: false,
                    ..
                }
            ),
        },
    )?;
    if let Some((i, n)) = shard {
        write_shard_manifest(&out, i, n, &cfg, &digest)?;
        return Ok(Outcome::Shard {
            i,
            n,
            episodes: data.episodes.len(),
            counts: data.counts.clone(),
            dir: out.join("episodes"),
        });
    }
    // a stop asked for during the probes' last step or the replays ends here, before the report
    HarnessError::check_interrupt()?;
    let baseline = match &cfg.baseline {
        Some(spec) => Some(baseline(spec, config, &out, o, &cfg)?),
        None => None,
    };
    let written = crate::output::write_report(&data, &out, o.jobs, baseline.as_ref())
        .map_err(|e| HarnessError::io(out.display(), e))?;
    Ok(Outcome::Report {
        written: Box::new(written),
        out,
    })
}

/// Locks every shard folder (once per folder, not `out` itself), checks their manifests
/// against `sha256` and merges their episode files into `out`; returns the shard locks, to be
/// held to the end.
fn merge(
    shards: &[PathBuf],
    out: &Path,
    origin: &str,
    sha256: &str,
    progress: &dyn Progress,
) -> Result<Vec<crate::lock::FolderLock>, HarnessError> {
    let mut shard_locks = Vec::new();
    // no shard is still being written: each shard folder is locked too (once per folder)
    let same = |a: &Path, b: &Path| matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y);
    for (k, s) in shards.iter().enumerate() {
        if same(s, out) || shards[..k].iter().any(|t| same(s, t)) || !s.is_dir() {
            continue;
        }
        shard_locks.push(crate::lock::take(
            s,
            "report merge (reading)",
            None,
            &|l| progress.note(l),
        )?);
    }
    check_manifests(shards, origin, sha256)?;
    let copied = crate::output::merge_shards(shards, out, Some(sha256))?;
    progress.note(&format!(
        "merged {copied} episode files from {} shard(s)",
        shards.len()
    ));
    Ok(shard_locks)
}

fn write_shard_manifest(
    out: &Path,
    i: usize,
    n: usize,
    cfg: &ExperimentConfig,
    digest: &FileDigest,
) -> Result<(), HarnessError> {
    let manifest = ShardManifest {
        shard: [i + 1, n],
        experiment: cfg.name.clone(),
        origin: digest.path.clone(),
        sha256: digest.sha256.clone(),
    };
    let dir = out.join("shards");
    let path = dir.join(format!("{}-of-{n}.json", i + 1));
    std::fs::create_dir_all(&dir).map_err(|e| HarnessError::io(dir.display(), e))?;
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| HarnessError::Internal {
        what: path.display().to_string(),
        msg: e.to_string(),
    })?;
    crate::io::write_atomic(&path, text.as_bytes()).map_err(|e| HarnessError::io(path.display(), e))
}

/// Where the baseline `spec` is: relative to the experiment file's folder.
fn baseline_path(spec: &str, config: Option<&Path>) -> PathBuf {
    config
        .and_then(Path::parent)
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .join(spec)
}

/// Checks the baseline before any episode runs: an experiment file that parses and names no
/// baseline of its own, or a report folder whose report.json reads. Errors name the field.
fn check_baseline(spec: &str, config: Option<&Path>) -> Result<(), HarnessError> {
    let path = baseline_path(spec, config);
    let from = config.map_or("experiment".into(), |p| p.display().to_string());
    let refuse = |e: String| refused(format!("{from}: `baseline`: {}: {e}", path.display()));
    if spec.ends_with(".toml") {
        let (b, _, _) = experiment_source(Some(&path)).map_err(|e| refuse(e.to_string()))?;
        if b.baseline.is_some() {
            return Err(refuse("names a baseline of its own".into()));
        }
    } else {
        crate::report::load(&path.join("report.json")).map_err(|e| {
            refuse(format!(
                "expected an experiment file (.toml) or a report folder with report.json: {e}"
            ))
        })?;
    }
    Ok(())
}

/// The baseline `spec` names (relative to the experiment file's folder): an experiment file,
/// run into `out/baseline` (it must not name a baseline itself), or a report folder.
fn baseline(
    spec: &str,
    config: Option<&Path>,
    out: &Path,
    o: &JobOptions,
    cfg: &ExperimentConfig,
) -> Result<Baseline, HarnessError> {
    let path = baseline_path(spec, config);
    let report_dir = if spec.ends_with(".toml") {
        let (b, _, _) = experiment_source(Some(&path))?;
        if b.baseline.is_some() {
            return Err(refused(format!(
                "{}: baseline: the baseline's experiment {} names a baseline of its own",
                config.map_or("experiment".into(), |p| p.display().to_string()),
                path.display()
            )));
        }
        let b_out = out.join("baseline");
        o.progress.note(&format!(
            "baseline: {} -> {}",
            path.display(),
            b_out.display()
        ));
        execute(&JobOptions {
            config: Some(path.clone()),
            out: Some(b_out.clone()),
            jobs: o.jobs,
            progress: crate::progress::silent(),
            job: Job::Run,
        })?;
        b_out
    } else {
        path
    };
    let json = report_dir.join("report.json");
    let report = crate::report::load(&json)?;
    if crate::report::manifest::is_unsealed(&report_dir) {
        o.progress
            .note(&crate::report::manifest::unsealed_warning(&report_dir));
    }
    // the settings in which the experiments differ (their names and sources aside)
    let value = |v: &ExperimentConfig| {
        serde_json::to_value(v).map_err(|e| HarnessError::Internal {
            what: "baseline".into(),
            msg: e.to_string(),
        })
    };
    let (a, b) = (value(&report.settings.experiment)?, value(cfg)?);
    let keys: std::collections::BTreeSet<&String> = a
        .as_object()
        .into_iter()
        .chain(b.as_object())
        .flat_map(|m| m.keys())
        .collect();
    let differs = keys
        .into_iter()
        .filter(|k| !["name", "sources", "baseline"].contains(&k.as_str()))
        .filter(|k| a.get(k.as_str()) != b.get(k.as_str()))
        .cloned()
        .collect();
    Ok(Baseline {
        name: report.settings.experiment.name.clone(),
        report: json.display().to_string(),
        differs,
        claims: report.claims,
    })
}

/// Refuses shards whose manifests name another experiment than the merge's (`sha256`).
fn check_manifests(shards: &[PathBuf], origin: &str, sha256: &str) -> Result<(), HarnessError> {
    let mut wrong = Vec::new();
    for s in shards {
        let dir = s.join("shards");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue; // no manifest: the episode files' settings are checked one by one
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.extension().is_none_or(|x| x != "json") {
                continue;
            }
            let m: ShardManifest = crate::input::read_json(&path)?;
            if m.sha256 != sha256 {
                wrong.push(format!(
                    "{}: shard {}/{} ran `{}` ({}, sha256 {}…)",
                    path.display(),
                    m.shard[0],
                    m.shard[1],
                    m.experiment,
                    m.origin,
                    &m.sha256.get(..12).unwrap_or(&m.sha256)
                ));
            }
        }
    }
    if !wrong.is_empty() {
        return Err(refused(format!(
            "the shards ran another experiment than {origin} (sha256 {}…): give `--config` the file they ran\n  {}",
            sha256.get(..12).unwrap_or(sha256),
            wrong.join("\n  ")
        )));
    }
    Ok(())
}

/// Refuses a run whose output folder, or any file it writes there, is one of the files it
/// reads (the experiment file, the replay dataset, a critic file) or inside an input folder,
/// by identity (device and inode, links followed): writing would destroy what was read.
pub fn refuse_outputs_over_inputs(
    out: &Path,
    config: Option<&Path>,
    cfg: &ExperimentConfig,
) -> Result<(), HarnessError> {
    let mut inputs: Vec<PathBuf> = config.into_iter().map(Path::to_path_buf).collect();
    if let Some(r) = &cfg.replay {
        if r.dataset != "default" {
            inputs.push(PathBuf::from(&r.dataset));
        }
    }
    inputs.extend(cfg.critic_file.iter().map(PathBuf::from));
    let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    let refuse = |e: std::io::Error| refused(e.to_string());
    // the folder itself first: a run would write into what it reads
    crate::io::refuse_over_input(out, &refs).map_err(refuse)?;
    let mut outputs: Vec<PathBuf> = crate::output::RUN_FILES
        .iter()
        .map(|n| out.join(n))
        .collect();
    if let Ok(rd) = std::fs::read_dir(out.join("figures")) {
        outputs.extend(rd.take(1000).filter_map(|e| e.ok()).map(|e| e.path()));
    }
    for p in &outputs {
        crate::io::refuse_over_input(p, &refs).map_err(refuse)?;
    }
    Ok(())
}
