//! The files the long-running commands write: the report, summary and figures of an experiment
//! (`mpcrl run`), the merge of sharded runs' episode files (`mpcrl report merge`), the results of
//! `mpcrl tune` and `mpcrl bench`, and an episode's records streamed to a file.
//!
//! Every file is written whole through [`write_atomic`]. The I/O errors name the folder or file
//! where the command line names it.

use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};

use crate::episode::{self, EpisodeConfig, EpisodeResult, StepRecord};
use crate::error::HarnessError;
use crate::io::write_atomic;
use crate::report::{self, manifest};
use crate::results::report::Report;
use crate::results::RunData;

/// `path: error` as an I/O error of the same kind.
/// `e` with `path` in front.
pub(crate) fn at(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// A JSON text of `value` (pretty).
pub(crate) fn pretty<T: serde::Serialize>(value: &T) -> io::Result<String> {
    serde_json::to_string_pretty(value).map_err(io::Error::other)
}

/// Copies the episode files (`episodes/*.json`, hidden files left out) of every shard's output
/// folder into `out/episodes`, which is created: [`check_shards`], then [`commit_shards`].
/// Returns the number of distinct files copied.
pub fn merge_shards(
    shards: &[PathBuf],
    out: &Path,
    experiment_sha256: Option<&str>,
) -> Result<usize, HarnessError> {
    let checked = check_shards(shards, experiment_sha256)?;
    commit_shards(&checked, out)
}

/// The episode files a merge copies, checked: file name → (its first path, the sha256 of its
/// bytes).
pub struct CheckedShards(BTreeMap<std::ffi::OsString, (PathBuf, String)>);

/// A reason a shard's episode file is refused, or `None` for a good one: unreadable, not an
/// episode file, failing its digest or invariants ([`crate::results::EpisodeFile::check`]), or
/// run for another experiment file than `experiment_sha256`.
fn refusal(path: &Path, bytes: &str, experiment_sha256: Option<&str>) -> Option<String> {
    let file = match serde_json::from_str::<crate::results::EpisodeFile>(bytes) {
        Ok(f) => f,
        Err(err) => return Some(format!("{}: not an episode file: {err}", path.display())),
    };
    if let Err(err) = file.check() {
        return Some(format!("{}: {err}", path.display()));
    }
    match (experiment_sha256, &file.experiment_sha256) {
        (Some(want), Some(got)) if want != got => Some(format!(
            "{}: run for another experiment file (sha256 {}…, the merge's {}…)",
            path.display(),
            &got.chars().take(12).collect::<String>(),
            &want.chars().take(12).collect::<String>()
        )),
        _ => None,
    }
}

/// Reads and checks every episode file of the shards before anything is written: an unreadable
/// or refused one ([`refusal`]), or two shards holding one episode (one file name) with
/// different contents, refuses the merge naming the files; the same episode with the same bytes
/// in two shards is kept once. A shard that holds a report set must hold it whole.
pub fn check_shards(
    shards: &[PathBuf],
    experiment_sha256: Option<&str>,
) -> Result<CheckedShards, HarnessError> {
    use std::collections::btree_map::Entry;
    let mut unreadable = Vec::new();
    let mut conflicts = Vec::new();
    let mut seen: BTreeMap<std::ffi::OsString, (PathBuf, String)> = BTreeMap::new();
    for s in shards {
        let dir = s.join("episodes");
        if !s.is_dir() {
            return Err(HarnessError::io(
                s.display(),
                std::io::Error::new(std::io::ErrorKind::NotFound, "no shard folder here"),
            ));
        }
        // a shard that holds a report set (a whole run merged again) must hold it whole
        manifest::verify(s)?;
        if !dir.exists() {
            continue; // a shard with no episode of its own (more shards than episodes)
        }
        let entries = std::fs::read_dir(&dir).map_err(|e| HarnessError::io(dir.display(), e))?;
        for e in entries {
            HarnessError::check_interrupt()?;
            let e = e.map_err(|e| HarnessError::io(dir.display(), e))?;
            let name = e.file_name();
            let text = name.to_string_lossy();
            if !text.ends_with(".json") || text.starts_with('.') {
                continue;
            }
            let path = e.path();
            let bytes = match crate::io::read_text_input(&path, crate::results::MAX_EPISODE_FILE) {
                Ok(t) => t,
                Err(err) => {
                    unreadable.push(format!("{}: {err}", path.display()));
                    continue;
                }
            };
            if let Some(why) = refusal(&path, &bytes, experiment_sha256) {
                unreadable.push(why);
                continue;
            }
            let digest = content_digest(&bytes);
            match seen.entry(name) {
                Entry::Vacant(v) => {
                    v.insert((path, digest));
                }
                Entry::Occupied(o) if o.get().1 != digest => conflicts.push(format!(
                    "{} and {} hold one episode with different contents",
                    o.get().0.display(),
                    path.display()
                )),
                Entry::Occupied(_) => {} // the same bytes twice: one copy
            }
        }
    }
    refuse_shard_problems(shards.len(), &mut unreadable, &mut conflicts)?;
    Ok(CheckedShards(seen))
}

/// Refuses a merge of `shards` folders with unreadable or conflicting episode files, naming
/// the first 40 of each (the unreadable ones first).
fn refuse_shard_problems(
    shards: usize,
    unreadable: &mut Vec<String>,
    conflicts: &mut Vec<String>,
) -> Result<(), HarnessError> {
    for (what, list) in [
        ("cannot be read (rerun their shards)", unreadable),
        (
            "conflict (rerun one of the shards, or merge the one you trust)",
            conflicts,
        ),
    ] {
        if list.is_empty() {
            continue;
        }
        let n = list.len();
        list.truncate(40);
        return Err(HarnessError::Input(crate::input::InputError::File {
            path: format!("{shards} shard folder(s)"),
            msg: format!(
                "{n} episode file(s) {what}:\n  {}{}",
                list.join("\n  "),
                if n > 40 {
                    format!("\n  … and {} more", n - 40)
                } else {
                    String::new()
                }
            ),
        }));
    }
    Ok(())
}

/// Copies the checked episode files into `out/episodes`, each read again and refused when its
/// bytes changed since the check; returns how many.
pub fn commit_shards(checked: &CheckedShards, out: &Path) -> Result<usize, HarnessError> {
    let dest = out.join("episodes");
    std::fs::create_dir_all(&dest).map_err(|e| HarnessError::io(dest.display(), e))?;
    for (name, (path, digest)) in &checked.0 {
        HarnessError::check_interrupt()?;
        let bytes = crate::io::read_text_input(path, crate::results::MAX_EPISODE_FILE)
            .map_err(|e| HarnessError::io(path.display(), e))?;
        if content_digest(&bytes) != *digest {
            return Err(HarnessError::io(
                path.display(),
                std::io::Error::other("changed while the merge read it: rerun the merge"),
            ));
        }
        write_atomic(&dest.join(name), bytes.as_bytes())
            .map_err(|e| HarnessError::io(dest.join(name).display(), e))?;
    }
    Ok(checked.0.len())
}

/// The fields of an episode file that differ between two runs of one episode on the same
/// inputs: wall-clock measurements and where and when it ran.
const TIMING_FIELDS: [&str; 8] = [
    "latency_s",
    "solve_time_s",
    "deadline_misses",
    "time_s",
    "wall_s",
    "created",
    "environment",
    "jobs",
];

/// The sha256 of an episode file's JSON with its [`TIMING_FIELDS`] removed (at any depth): two
/// shards' copies of one episode (the pre-training episodes every shard computes) agree on it
/// exactly when their results do.
fn content_digest(text: &str) -> String {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                for k in TIMING_FIELDS {
                    m.remove(k);
                }
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap_or(serde_json::Value::Null);
    strip(&mut v);
    // the file's own digest covers its timing too
    if let Some(m) = v.as_object_mut() {
        m.remove("sha256");
    }
    crate::environment::sha256_hex(v.to_string().as_bytes())
}

/// What [`write_report`] wrote.
#[derive(Clone, Debug)]
pub struct WrittenReport {
    /// The report (`report.json`).
    pub report: Report,
    /// Its Markdown summary (`summary.md`).
    pub summary: String,
    /// The figures written (under `figures/`).
    pub figures: Vec<PathBuf>,
}

/// The baseline a run's claims are set beside.
pub struct Baseline {
    /// Its experiment's name.
    pub name: String,
    /// Where its report is.
    pub report: String,
    /// The settings in which the experiments differ.
    pub differs: Vec<String>,
    /// Its claims.
    pub claims: Option<crate::claims::Claims>,
}

/// The files a run writes directly in its folder (beside `figures/`, `episodes/` and the lock).
pub const RUN_FILES: [&str; 7] = [
    "report.json",
    "summary.md",
    "episodes.csv",
    "steps.csv",
    "groups.csv",
    "report.html",
    manifest::MANIFEST,
];

/// Builds the report of a finished run (`jobs` parallel probes and replays) and writes
/// `out/report.json`, `out/summary.md`, the tidy tables `out/{episodes,steps,groups}.csv`, the
/// figures under `out/figures` and the page `out/report.html` that shows them all. With a
/// `baseline`, the report sets its claims' verdicts beside the baseline report's.
pub fn write_report(
    data: &RunData,
    out: &Path,
    jobs: usize,
    baseline: Option<&Baseline>,
) -> io::Result<WrittenReport> {
    write_report_set(data, out, jobs, baseline, "run", &[])
}

/// [`write_report`] for the command `command`, its manifest also listing `extra` (files the
/// command wrote into `out` before: an episode file, a drive's log and bag).
pub fn write_report_set(
    data: &RunData,
    out: &Path,
    jobs: usize,
    baseline: Option<&Baseline>,
    command: &str,
    extra: &[PathBuf],
) -> io::Result<WrittenReport> {
    let mut report = report::build(data, jobs)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e.to_string()))?;
    report.baseline = baseline.map(|b| {
        crate::claims::compare::compare(
            &b.name,
            &b.report,
            b.differs.clone(),
            b.claims.as_ref(),
            report.claims.as_ref(),
        )
    });
    let summary = report::summarize(&report);
    let texts = [
        ("report.json", pretty(&report)?),
        ("summary.md", summary.clone()),
        ("episodes.csv", report::tidy::episodes_csv(data)?),
        ("steps.csv", report::tidy::steps_csv(data)?),
        ("groups.csv", report::tidy::groups_csv(&report)?),
    ];
    // from here until the seal, readers refuse the folder: its files may come from two runs
    manifest::begin(out, command).map_err(|e| at(out, e))?;
    let mut files = extra.to_vec();
    for (name, text) in texts {
        let path = out.join(name);
        write_atomic(&path, text.as_bytes()).map_err(|e| at(out, e))?;
        files.push(path);
    }
    let figures =
        crate::figures::write_all(&out.join("figures"), data, &report).map_err(io::Error::other)?;
    files.extend(figures.iter().cloned());
    let page = report::html::write(
        out,
        &report::html::Page {
            title: format!("mpcrl run: report `{}`", report.name),
            markdown: &summary,
            figures: figures.clone(),
            environment: &report.environment,
            provenance: &report.provenance,
            timing_note: &report.timing_note,
        },
    )
    .map_err(|e| at(out, e))?;
    files.push(page);
    manifest::seal(out, command, &files).map_err(|e| at(out, e))?;
    Ok(WrittenReport {
        report,
        summary,
        figures,
    })
}

/// Runs an episode streaming its records to `path` as JSON Lines (see
/// [`episode::run_streaming`]), through a temporary file in the same folder renamed at the end,
/// or straight into a FIFO or character device; other kinds of path are refused
/// ([`crate::io::output_target`]).
pub fn stream_episode(cfg: &EpisodeConfig, path: &Path) -> Result<EpisodeResult, HarnessError> {
    let file_error = |msg: String| HarnessError::io(path.display(), io::Error::other(msg));
    let target = crate::io::output_target(path).map_err(|e| file_error(e.to_string()))?;
    // the records as JSON Lines into `w`, which is handed back for the caller to finish
    fn run_into<W: io::Write>(
        cfg: &EpisodeConfig,
        w: W,
    ) -> Result<(EpisodeResult, io::Result<W>), HarnessError> {
        use std::io::Write;
        let mut w = io::BufWriter::new(w);
        let mut sink = |r: &StepRecord| -> io::Result<()> {
            serde_json::to_writer(&mut w, r)?;
            w.write_all(b"\n")
        };
        let res = episode::run_streaming(cfg, &mut sink)?;
        Ok((res, w.into_inner().map_err(|e| e.into_error())))
    }
    let res = match target {
        // a FIFO or character device: streamed into as the episode runs
        crate::io::OutputTarget::Stream(p) => {
            let f = crate::io::open_stream(&p).map_err(|e| file_error(e.to_string()))?;
            let (res, f) = run_into(cfg, f)?;
            f.map_err(|e| file_error(e.to_string()))?;
            res
        }
        crate::io::OutputTarget::Replace(p) => {
            let dir = crate::io::folder_of(&p);
            let tmp = crate::io::temp_in(dir).map_err(|e| file_error(e.to_string()))?;
            let (res, tmp) = run_into(cfg, tmp)?;
            tmp.map_err(|e| file_error(e.to_string()))?
                .persist(&p)
                .map_err(|e| file_error(e.error.to_string()))?;
            res
        }
    };
    Ok(res)
}
