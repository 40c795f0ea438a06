//! `mpcrl run`: an experiment (default: the paper's protocol), its report and figures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use mpcrl::experiment::{RunOptions, PAPER_TOML};

use super::{experiment_config, parse_shard};

#[derive(Args)]
pub struct RunArgs {
    /// Experiment file (TOML); default: the embedded experiments/paper.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (default reports/<name>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// No progress bar, one summary line.
    #[arg(long)]
    quiet: bool,
    /// Run only shard I of N (1-based, e.g. 2/8); merge the shards with `mpcrl report merge`.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
}

/// Runs the experiment and writes its report, summary and figures (a shard: its episodes only).
pub fn exec(a: &RunArgs) -> Result<()> {
    run(&Run {
        config: a.config.as_deref(),
        out: a.out.clone(),
        jobs: a.jobs,
        quiet: a.quiet,
        shard: a.shard,
        merge: None,
    })
}

/// What [`run`] runs.
#[derive(Default)]
pub struct Run<'a> {
    /// The experiment file (None: the embedded paper protocol).
    pub config: Option<&'a Path>,
    /// Output folder (None: reports/<name>).
    pub out: Option<PathBuf>,
    /// Parallel episodes (None: the number of cores).
    pub jobs: Option<usize>,
    /// No progress bar, no summary printed.
    pub quiet: bool,
    /// Only shard `i` of `n` (0-based).
    pub shard: Option<(usize, usize)>,
    /// `report merge`: the shards merged first.
    pub merge: Option<Merge<'a>>,
}

/// How `report merge` runs: the shard folders (whose manifests must name the same experiment)
/// and whether episodes missing from them may be computed.
pub struct Merge<'a> {
    /// The shards' output folders.
    pub shards: &'a [PathBuf],
    /// Compute planned episodes no shard holds (else: an error naming each).
    pub compute_missing: bool,
}

/// A shard's manifest, `OUT/shards/I-of-N.json`: which experiment it ran.
#[derive(serde::Serialize, serde::Deserialize)]
struct ShardManifest {
    shard: [usize; 2],
    experiment: String,
    origin: String,
    sha256: String,
}

/// `mpcrl run` with these options; `report merge` runs it on the merged episodes (`merge`).
pub fn run(r: &Run<'_>) -> Result<()> {
    let Run {
        config,
        ref out,
        jobs,
        quiet,
        shard,
        ref merge,
    } = *r;
    let (cfg, origin, digest) =
        experiment_config(config, "experiments/paper.toml (embedded)", PAPER_TOML)?;
    let jobs = super::jobs_arg(jobs)?;
    let out = out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports").join(&cfg.name));
    refuse_outputs_over_inputs(&out, config, &cfg)?;
    // held to the end: no second run, merge or the same shard writes here meanwhile
    let what = match (shard, merge) {
        (Some((i, n)), _) => format!("run --shard {}/{n}", i + 1),
        (None, Some(_)) => "report merge".into(),
        (None, None) => "run".into(),
    };
    let _lock = super::lock_out(&out, &what, shard)?;
    let mut _shard_locks = Vec::new();
    if let Some(m) = &merge {
        // no shard is still being written: each shard folder is locked too (once per folder)
        let same = |a: &Path, b: &Path| matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y);
        for (k, s) in m.shards.iter().enumerate() {
            if same(s, &out) || m.shards[..k].iter().any(|t| same(s, t)) || !s.is_dir() {
                continue;
            }
            _shard_locks.push(super::lock_out(s, "report merge (reading)", None)?);
        }
        check_manifests(m.shards, &origin, &digest.sha256)?;
        let copied = mpcrl::output::merge_shards(m.shards, &out, Some(&digest.sha256))?;
        eprintln!(
            "merged {copied} episode files from {} shard(s)",
            m.shards.len()
        );
    }
    // the baseline is resolved before the first episode: a misspelt file is refused now, naming
    // the field, not after every episode has run
    if let Some(spec) = &cfg.baseline {
        check_baseline(spec, config)?;
    }
    let t0 = Instant::now();
    let data = mpcrl::experiment::run(
        &cfg,
        &RunOptions {
            out: out.clone(),
            jobs,
            progress: super::progress::bar(quiet),
            origin,
            shard,
            experiment_digest: Some(digest.clone()),
            reuse_only: merge.as_ref().is_some_and(|m| !m.compute_missing),
        },
    )?;
    if let Some((i, n)) = shard {
        let manifest = ShardManifest {
            shard: [i + 1, n],
            experiment: cfg.name.clone(),
            origin: digest.path.clone(),
            sha256: digest.sha256.clone(),
        };
        let path = out.join("shards").join(format!("{}-of-{n}.json", i + 1));
        std::fs::create_dir_all(out.join("shards"))
            .map_err(|e| anyhow::anyhow!("{}: {e}", out.join("shards").display()))?;
        mpcrl::io::write_atomic(&path, serde_json::to_string_pretty(&manifest)?.as_bytes())
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let c = &data.counts;
        eprintln!(
            "shard {}/{n}: {} episodes ({} computed, {} reused) in {} -> merge with `mpcrl report merge`",
            i + 1,
            data.episodes.len(),
            c.computed,
            c.reused,
            out.join("episodes").display()
        );
        return Ok(());
    }
    // a stop asked for during the probes' last step or the replays ends here, before the report
    mpcrl::error::HarnessError::check_interrupt()?;
    let baseline = match &cfg.baseline {
        Some(spec) => Some(baseline(spec, config, &out, jobs, &cfg)?),
        None => None,
    };
    let w = mpcrl::output::write_report(&data, &out, jobs, baseline.as_ref())?;
    let c = &w.report.episodes;
    eprintln!(
        "{} episodes ({} computed, {} reused), {} groups, {} figures -> {} in {:.1} s",
        c.total,
        c.computed,
        c.reused,
        w.report.groups.len(),
        w.figures.len(),
        out.join("report.json").display(),
        t0.elapsed().as_secs_f64()
    );
    // which settings are the paper's, and which are not
    for (kind, names) in mpcrl::experiment::sources::by_kind(&w.report.settings.experiment.sources)
    {
        if !names.is_empty() {
            eprintln!("settings {}: {}", kind.phrase(), names.join(", "));
        }
    }
    if !quiet {
        print!("{}", w.summary);
    }
    Ok(())
}

/// Where the baseline `spec` is: relative to the experiment file's folder.
fn baseline_path(spec: &str, config: Option<&Path>) -> std::path::PathBuf {
    config
        .and_then(Path::parent)
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .join(spec)
}

/// Checks the baseline before any episode runs: an experiment file that parses and names no
/// baseline of its own, or a report folder whose report.json reads. Errors name the field.
fn check_baseline(spec: &str, config: Option<&Path>) -> Result<()> {
    let path = baseline_path(spec, config);
    let from = config.map_or("experiment".into(), |p| p.display().to_string());
    let refuse = |e: String| anyhow::anyhow!("{from}: `baseline`: {}: {e}", path.display());
    if spec.ends_with(".toml") {
        let (b, _, _) =
            experiment_config(Some(&path), "", "").map_err(|e| refuse(e.to_string()))?;
        if b.baseline.is_some() {
            return Err(refuse("names a baseline of its own".into()));
        }
    } else {
        mpcrl::report::load(&path.join("report.json")).map_err(|e| {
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
    jobs: usize,
    cfg: &mpcrl::experiment::ExperimentConfig,
) -> Result<mpcrl::output::Baseline> {
    let path = baseline_path(spec, config);
    let report_dir = if spec.ends_with(".toml") {
        let (b, _, _) = experiment_config(Some(&path), "", "")?;
        if b.baseline.is_some() {
            anyhow::bail!(
                "{}: baseline: the baseline's experiment {} names a baseline of its own",
                config.map_or("experiment".into(), |p| p.display().to_string()),
                path.display()
            );
        }
        let b_out = out.join("baseline");
        eprintln!("baseline: {} -> {}", path.display(), b_out.display());
        run(&Run {
            config: Some(&path),
            out: Some(b_out.clone()),
            jobs: Some(jobs),
            quiet: true,
            ..Run::default()
        })?;
        b_out
    } else {
        path
    };
    let json = report_dir.join("report.json");
    let report = mpcrl::report::load(&json)?;
    super::warn_unsealed(&json);
    // the settings in which the experiments differ (their names and sources aside)
    let (a, b) = (
        serde_json::to_value(&report.settings.experiment)?,
        serde_json::to_value(cfg)?,
    );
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
    Ok(mpcrl::output::Baseline {
        name: report.settings.experiment.name.clone(),
        report: json.display().to_string(),
        differs,
        claims: report.claims,
    })
}

/// Refuses shards whose manifests name another experiment than the merge's (`sha256`).
fn check_manifests(shards: &[PathBuf], origin: &str, sha256: &str) -> Result<()> {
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
            let m: ShardManifest = mpcrl::input::read_json(&path)?;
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
        anyhow::bail!(
            "the shards ran another experiment than {origin} (sha256 {}…): give `--config` the file they ran\n  {}",
            sha256.get(..12).unwrap_or(sha256),
            wrong.join("\n  ")
        );
    }
    Ok(())
}

/// Refuses a run whose output folder, or any file it writes there, is one of the files it
/// reads (the experiment file, the replay dataset, a critic file) or inside an input folder,
/// by identity (device and inode, links followed): writing would destroy what was read.
pub(super) fn refuse_outputs_over_inputs(
    out: &Path,
    config: Option<&Path>,
    cfg: &mpcrl::experiment::ExperimentConfig,
) -> Result<()> {
    let mut inputs: Vec<PathBuf> = config.into_iter().map(Path::to_path_buf).collect();
    if let Some(r) = &cfg.replay {
        if r.dataset != "default" {
            inputs.push(PathBuf::from(&r.dataset));
        }
    }
    inputs.extend(cfg.critic_file.iter().map(PathBuf::from));
    let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    // the folder itself first: a run would write into what it reads
    mpcrl::io::refuse_over_input(out, &refs)?;
    let mut outputs: Vec<PathBuf> = mpcrl::output::RUN_FILES
        .iter()
        .map(|n| out.join(n))
        .collect();
    if let Ok(rd) = std::fs::read_dir(out.join("figures")) {
        outputs.extend(rd.take(1000).filter_map(|e| e.ok()).map(|e| e.path()));
    }
    for o in &outputs {
        mpcrl::io::refuse_over_input(o, &refs)?;
    }
    Ok(())
}
