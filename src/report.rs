//! The JSON performance report (schema in `reports/README.md`), its Markdown summary, the
//! comparison of two reports, and safe file writing.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use mpcrl_solvers::{make_backend, BackendSettings};
use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::experiment::{CriticMode, EpisodeFile, ExperimentConfig, ProbeGaps, RunCounts, RunData};
use crate::problem::InputError;
use crate::replay::BackendSummary;
use crate::stats::quantile;

/// Version of the report schema; bumped on any incompatible change.
pub const SCHEMA_VERSION: u32 = 1;
/// Shift of the shifted geometric mean of latencies [s].
pub const SGM_SHIFT_S: f64 = 1e-5;
/// Distance [m] and heading error [rad] within which the robot counts as at the goal.
pub const STABLE_DISTANCE_M: f64 = 0.05;
/// Heading tolerance [rad] of the stabilisation test.
pub const STABLE_HEADING_RAD: f64 = 0.1;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so that a
/// reader never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    tmp.write_all(bytes)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Mean, standard deviation, min and max of a sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation (n − 1).
    pub std: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
}

impl Summary {
    /// Summarises `v` (None when empty).
    pub fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Some(Summary {
            n,
            mean,
            std: var.sqrt(),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// Shifted geometric mean exp(mean(ln(tᵢ + s))) − s; None for an empty sample or a negative value.
pub fn shifted_geometric_mean(v: &[f64], shift: f64) -> Option<f64> {
    if v.is_empty() || shift <= 0.0 || v.iter().any(|x| *x < 0.0 || !x.is_finite()) {
        return None;
    }
    Some((v.iter().map(|x| (x + shift).ln()).sum::<f64>() / v.len() as f64).exp() - shift)
}

/// Latency statistics of a group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Median [s].
    pub p50: f64,
    /// 95th percentile [s].
    pub p95: f64,
    /// 99th percentile [s].
    pub p99: f64,
    /// Maximum [s].
    pub max: f64,
    /// Shifted geometric mean [s].
    pub shifted_geometric_mean: f64,
    /// Its shift [s].
    pub shift_s: f64,
}

/// Critic statistics of a group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CriticStats {
    /// Mean over episodes of the TD rms, per second of episode time: [t, mean].
    pub td_rms_over_time: Vec<[f64; 2]>,
    /// Mean over episodes of the final weights.
    pub final_theta_mean: Vec<f64>,
    /// Accepted updates (all episodes).
    pub updates: u64,
    /// Rejected updates (all episodes).
    pub rejected: u64,
}

/// Statistics of one (controller, backend, horizon, critic mode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Controller.
    pub controller: Controller,
    /// Backend.
    pub backend: String,
    /// Horizon [s].
    pub horizon_s: f64,
    /// N.
    pub horizon_steps: usize,
    /// Critic mode.
    pub critic: CriticMode,
    /// Episodes (starts × runs).
    pub episodes: usize,
    /// Accumulated cost over episodes.
    pub accumulated_cost: Summary,
    /// Stabilisation time over the episodes that stabilised (None if none did).
    pub stabilisation_time_s: Option<Summary>,
    /// Episodes that stabilised (stayed within 0.05 m and 0.1 rad from some time to the end).
    pub stabilised: usize,
    /// stabilised / episodes.
    pub success_rate: f64,
    /// Final distance [m].
    pub final_distance: Summary,
    /// Final |heading error| [rad].
    pub final_heading_error: Summary,
    /// Solve latency over all steps.
    pub latency_s: LatencyStats,
    /// Steps.
    pub steps: usize,
    /// The deadline: the control period [s].
    pub deadline_s: f64,
    /// Solves longer than the deadline.
    pub deadline_misses: usize,
    /// Status counts over all steps.
    pub status_counts: BTreeMap<String, u64>,
    /// Mean iterations per solve.
    pub iterations_mean: f64,
    /// Most iterations of a solve.
    pub iterations_max: u64,
    /// Fallback actions applied.
    pub fallbacks: u64,
    /// Objective gap to the best backend on common probe states.
    pub objective_gap: Option<ProbeGaps>,
    /// Critic (RQL/SQL).
    pub critic_stats: Option<CriticStats>,
}

/// One replay (controller, horizon) over the report's dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayGroup {
    /// Controller.
    pub controller: Controller,
    /// Horizon [s].
    pub horizon_s: f64,
    /// Dataset source.
    pub dataset: String,
    /// States replayed.
    pub states: usize,
    /// Per backend.
    pub backends: BTreeMap<String, BackendSummary>,
}

/// The paper's claim (SQL ≤ RQL ≤ MPC in mean accumulated cost) checked per horizon, backend
/// and critic mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FindingRow {
    /// Horizon [s].
    pub horizon_s: f64,
    /// Backend.
    pub backend: String,
    /// Critic mode of RQL and SQL.
    pub critic: CriticMode,
    /// Mean accumulated cost of MPC.
    pub mpc: f64,
    /// Of RQL.
    pub rql: f64,
    /// Of SQL.
    pub sql: f64,
    /// RQL ≤ MPC.
    pub rql_le_mpc: bool,
    /// SQL ≤ RQL.
    pub sql_le_rql: bool,
}

/// The machine and build.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Environment {
    /// mpcrl version.
    pub mpcrl_version: String,
    /// Git commit of the working tree, if known.
    pub git_commit: String,
    /// Versions of the solver crates (from Cargo.lock).
    pub solver_crates: BTreeMap<String, String>,
    /// CPU model.
    pub cpu_model: String,
    /// Logical cores.
    pub cores: usize,
    /// Operating system.
    pub os: String,
    /// Parallel episodes of this run.
    pub jobs: usize,
    /// Creation time (RFC 3339, UTC).
    pub created: String,
}

/// Settings of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// The experiment.
    pub experiment: ExperimentConfig,
    /// Every backend's settings.
    pub backends: BTreeMap<String, BackendSettings>,
    /// How each backend handled the bounds.
    pub bounds_handling: BTreeMap<String, String>,
    /// Stabilisation tolerances [m, rad].
    pub stabilisation_tolerance: [f64; 2],
}

/// The report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Schema version.
    pub schema_version: u32,
    /// Name.
    pub name: String,
    /// Machine and build.
    pub environment: Environment,
    /// Settings.
    pub settings: Settings,
    /// How latency was measured, and how parallel episodes affect it.
    pub timing_note: String,
    /// Episode counts of this invocation.
    pub episodes: RunCounts,
    /// Per (controller, backend, horizon, critic mode).
    pub groups: Vec<Group>,
    /// Replays over the dataset.
    pub replay: Vec<ReplayGroup>,
    /// The paper's finding, checked.
    pub paper_finding: Vec<FindingRow>,
}

const CARGO_LOCK: &str = include_str!("../Cargo.lock");

fn crate_versions() -> BTreeMap<String, String> {
    let wanted = ["clarabel", "argmin", "argmin-math", "nalgebra"];
    let mut out = BTreeMap::new();
    let mut name: Option<&str> = None;
    for line in CARGO_LOCK.lines() {
        if let Some(n) = line.strip_prefix("name = ") {
            name = Some(n.trim_matches('"'));
        } else if let (Some(v), Some(n)) = (line.strip_prefix("version = "), name) {
            if wanted.contains(&n) {
                out.entry(n.to_string())
                    .or_insert_with(|| v.trim_matches('"').to_string());
            }
            name = None;
        }
    }
    out
}

/// The environment of this process.
pub fn environment(jobs: usize) -> Environment {
    let git_commit = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .map(|c| {
            let dirty = std::process::Command::new("git")
                .args(["status", "--porcelain", "--untracked-files=no"])
                .current_dir(env!("CARGO_MANIFEST_DIR"))
                .output()
                .is_ok_and(|o| !o.stdout.is_empty());
            if dirty {
                format!("{c}-dirty")
            } else {
                c
            }
        })
        .unwrap_or_else(|| "unknown".into());
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    Environment {
        mpcrl_version: env!("CARGO_PKG_VERSION").into(),
        git_commit,
        solver_crates: crate_versions(),
        cpu_model,
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        os: std::env::consts::OS.into(),
        jobs,
        created: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
    }
}

/// First time after which the robot stays within the tolerances to the end (None if never).
pub fn stabilisation_time(e: &crate::episode::EpisodeResult) -> Option<f64> {
    let within =
        |s: &[f64; 3]| s[0].hypot(s[1]) <= STABLE_DISTANCE_M && s[2].abs() <= STABLE_HEADING_RAD;
    if !within(&e.final_state) {
        return None;
    }
    let mut t = e.steps as f64 * e.config.dt;
    for r in e.records.iter().rev() {
        if !within(&r.state) {
            break;
        }
        t = r.t;
    }
    Some(t)
}

fn group_of(c: &ExperimentConfig, eps: &[&EpisodeFile], gap: Option<ProbeGaps>) -> Group {
    let first = &eps[0].result;
    let cfg = &first.config;
    let costs: Vec<f64> = eps.iter().map(|e| e.result.accumulated_cost).collect();
    let stab: Vec<f64> = eps
        .iter()
        .filter_map(|e| stabilisation_time(&e.result))
        .collect();
    let mut times: Vec<f64> = eps
        .iter()
        .flat_map(|e| e.result.records.iter().map(|r| r.solve_time_s))
        .collect();
    times.sort_by(f64::total_cmp);
    let mut status_counts = BTreeMap::new();
    for e in eps {
        for (k, v) in &e.result.status_counts {
            *status_counts.entry(k.clone()).or_insert(0) += v;
        }
    }
    let its: Vec<u64> = eps
        .iter()
        .flat_map(|e| e.result.records.iter().map(|r| r.iterations))
        .collect();
    let critic_stats = cfg.controller.uses_critic().then(|| {
        let secs = c.duration.ceil() as usize;
        let mut sums = vec![(0.0, 0usize); secs.max(1)];
        for e in eps {
            for r in &e.result.records {
                if let Some(td) = r.td_rms {
                    let b = (r.t.floor() as usize).min(sums.len() - 1);
                    sums[b].0 += td;
                    sums[b].1 += 1;
                }
            }
        }
        let nf = first.critic.as_ref().map_or(0, |s| s.theta.len());
        let mut mean = vec![0.0; nf];
        for e in eps {
            if let Some(s) = &e.result.critic {
                for (m, v) in mean.iter_mut().zip(&s.theta) {
                    *m += v / eps.len() as f64;
                }
            }
        }
        CriticStats {
            td_rms_over_time: sums
                .iter()
                .enumerate()
                .filter(|(_, (_, n))| *n > 0)
                .map(|(i, (s, n))| [i as f64, s / *n as f64])
                .collect(),
            final_theta_mean: mean,
            updates: eps
                .iter()
                .filter_map(|e| e.result.critic.as_ref())
                .map(|s| s.updates)
                .sum(),
            rejected: eps
                .iter()
                .filter_map(|e| e.result.critic.as_ref())
                .map(|s| s.rejected)
                .sum(),
        }
    });
    Group {
        controller: cfg.controller,
        backend: cfg.backend.name().into(),
        horizon_s: eps[0].horizon_s,
        horizon_steps: cfg.horizon_steps,
        critic: eps[0].mode,
        episodes: eps.len(),
        accumulated_cost: Summary::of(&costs).expect("non-empty group"),
        stabilisation_time_s: Summary::of(&stab),
        stabilised: stab.len(),
        success_rate: stab.len() as f64 / eps.len() as f64,
        final_distance: Summary::of(
            &eps.iter()
                .map(|e| e.result.final_distance)
                .collect::<Vec<_>>(),
        )
        .expect("non-empty"),
        final_heading_error: Summary::of(
            &eps.iter()
                .map(|e| e.result.final_heading_error)
                .collect::<Vec<_>>(),
        )
        .expect("non-empty"),
        latency_s: LatencyStats {
            p50: quantile(&times, 0.5),
            p95: quantile(&times, 0.95),
            p99: quantile(&times, 0.99),
            max: times.last().copied().unwrap_or(f64::NAN),
            shifted_geometric_mean: shifted_geometric_mean(&times, SGM_SHIFT_S).unwrap_or(f64::NAN),
            shift_s: SGM_SHIFT_S,
        },
        steps: times.len(),
        deadline_s: cfg.dt,
        deadline_misses: times.iter().filter(|t| **t > cfg.dt).count(),
        status_counts,
        iterations_mean: its.iter().sum::<u64>() as f64 / its.len().max(1) as f64,
        iterations_max: its.iter().copied().max().unwrap_or(0),
        fallbacks: eps.iter().map(|e| e.result.fallbacks).sum(),
        objective_gap: gap,
        critic_stats,
    }
}

/// Aggregates a run into a report.
pub fn build(data: &RunData, jobs: usize) -> Report {
    let c = &data.config;
    let mut keys: BTreeMap<(Controller, String, String, CriticMode), Vec<&EpisodeFile>> =
        BTreeMap::new();
    for e in data
        .episodes
        .iter()
        .filter(|e| e.mode != CriticMode::Warmup)
    {
        let cfg = &e.result.config;
        keys.entry((
            cfg.controller,
            cfg.backend.name().to_string(),
            format!("{:.3}", e.horizon_s),
            e.mode,
        ))
        .or_default()
        .push(e);
    }
    let mut groups = Vec::new();
    for ((controller, backend, h, mode), eps) in &keys {
        let gap = data
            .probes
            .iter()
            .find(|((pc, ph, pm, pb), _)| {
                pc == controller && ph == h && pm == mode && pb.name() == backend
            })
            .map(|(_, g)| g.clone());
        groups.push(group_of(c, eps, gap));
    }
    // order: horizon, controller, critic mode, then backend in the configured order
    let pos = |b: &str| {
        c.backends
            .iter()
            .position(|k| k.name() == b)
            .unwrap_or(usize::MAX)
    };
    groups.sort_by(|a, b| {
        a.horizon_s
            .total_cmp(&b.horizon_s)
            .then(a.controller.cmp(&b.controller))
            .then(a.critic.cmp(&b.critic))
            .then(pos(&a.backend).cmp(&pos(&b.backend)))
    });
    let mut finding = Vec::new();
    for &h in &c.horizons_s {
        for &b in &c.backends {
            for mode in [CriticMode::Online, CriticMode::Pretrained] {
                let get = |ctl: Controller, m: CriticMode| {
                    groups
                        .iter()
                        .find(|g| {
                            g.controller == ctl
                                && g.backend == b.name()
                                && (g.horizon_s - h).abs() < 1e-9
                                && g.critic == m
                        })
                        .map(|g| g.accumulated_cost.mean)
                };
                if let (Some(mpc), Some(rql), Some(sql)) = (
                    get(Controller::Mpc, CriticMode::None),
                    get(Controller::Rql, mode),
                    get(Controller::Sql, mode),
                ) {
                    finding.push(FindingRow {
                        horizon_s: h,
                        backend: b.name().into(),
                        critic: mode,
                        mpc,
                        rql,
                        sql,
                        rql_le_mpc: rql <= mpc,
                        sql_le_rql: sql <= rql,
                    });
                }
            }
        }
    }
    let backends: BTreeMap<String, BackendSettings> = c
        .backends
        .iter()
        .map(|&k| (k.name().to_string(), c.backend_settings(k)))
        .collect();
    let bounds_handling = backends
        .iter()
        .map(|(k, s)| {
            (
                k.clone(),
                make_backend(s).map_or_else(|e| e.to_string(), |b| b.bounds_handling().to_string()),
            )
        })
        .collect();
    let replay = data
        .replays
        .iter()
        .map(|(ctl, h, r)| ReplayGroup {
            controller: *ctl,
            horizon_s: *h,
            dataset: r.dataset.source.clone(),
            states: r.dataset.states,
            backends: r.summary.clone(),
        })
        .collect();
    Report {
        schema_version: SCHEMA_VERSION,
        name: c.name.clone(),
        environment: environment(jobs),
        settings: Settings {
            experiment: c.clone(),
            backends,
            bounds_handling,
            stabilisation_tolerance: [STABLE_DISTANCE_M, STABLE_HEADING_RAD],
        },
        timing_note: format!(
            "Latency is the wall time of each actor solve alone (problem set-up, critic update and plant excluded), \
             measured with std::time::Instant inside the episode. This run had {jobs} parallel episode(s) on a machine with {} \
             logical core(s): with more than one job the episodes share caches, memory bandwidth and (on a shared machine) the \
             cores with other load, so latencies are somewhat higher and noisier than those of a serial run (--jobs 1); costs, \
             statuses and iterations do not depend on it. The shifted geometric mean uses a shift of {SGM_SHIFT_S} s.",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        ),
        episodes: data.counts.clone(),
        groups,
        replay,
        paper_finding: finding,
    }
}

/// Reads `DIR/report.json` (or a report file).
pub fn load(path: &Path) -> Result<Report, InputError> {
    let file = if path.is_dir() {
        path.join("report.json")
    } else {
        path.to_path_buf()
    };
    let r: Report = crate::problem::read_json(&file)?;
    if r.schema_version != SCHEMA_VERSION {
        return Err(InputError::field(
            &file.display().to_string(),
            "schema_version",
            format!("{} is not the supported {SCHEMA_VERSION}", r.schema_version),
        ));
    }
    Ok(r)
}

fn fmt_status(m: &BTreeMap<String, u64>) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Markdown tables of a report.
pub fn summarize(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Report `{}` (schema {}, mpcrl {}, commit {})\n",
        r.name,
        r.schema_version,
        r.environment.mpcrl_version,
        &r.environment.git_commit[..r.environment.git_commit.len().min(10)]
    );
    let _ = writeln!(
        s,
        "{} × {} cores, {} job(s), {}; {} episodes ({} computed, {} reused). Latency in ms; sgm = shifted geometric mean (shift {} ms); success = stays within {} m and {} rad to the end.\n",
        r.environment.cpu_model, r.environment.cores, r.environment.jobs, r.environment.created, r.episodes.total, r.episodes.computed, r.episodes.reused, SGM_SHIFT_S * 1e3, STABLE_DISTANCE_M, STABLE_HEADING_RAD
    );
    let _ = writeln!(s, "| horizon | controller | critic | backend | cost mean ± std | min … max | success | stab. time [s] | final dist [m] | p50 | p95 | p99 | max | sgm | misses | gap mean / max | statuses |");
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for g in &r.groups {
        let gap = g
            .objective_gap
            .as_ref()
            .map_or("–".into(), |p| format!("{:.1e} / {:.1e}", p.mean, p.max));
        let stab = g
            .stabilisation_time_s
            .as_ref()
            .map_or("–".into(), |t| format!("{:.1}", t.mean));
        let _ = writeln!(
            s,
            "| {:.1} s (N={}) | {} | {} | {} | {:.2} ± {:.2} | {:.2} … {:.2} | {}/{} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {} |",
            g.horizon_s, g.horizon_steps, g.controller, g.critic.name(), g.backend, g.accumulated_cost.mean, g.accumulated_cost.std, g.accumulated_cost.min, g.accumulated_cost.max,
            g.stabilised, g.episodes, stab, g.final_distance.mean, g.latency_s.p50 * 1e3, g.latency_s.p95 * 1e3, g.latency_s.p99 * 1e3, g.latency_s.max * 1e3,
            g.latency_s.shifted_geometric_mean * 1e3, g.deadline_misses, gap, fmt_status(&g.status_counts)
        );
    }
    if !r.paper_finding.is_empty() {
        let _ = writeln!(
            s,
            "\n### The paper's finding: SQL ≤ RQL ≤ MPC in mean accumulated cost\n"
        );
        let _ = writeln!(
            s,
            "| horizon | backend | RQL/SQL critic | MPC | RQL | SQL | RQL ≤ MPC | SQL ≤ RQL |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for f in &r.paper_finding {
            let yn = |b: bool| if b { "yes" } else { "no" };
            let _ = writeln!(
                s,
                "| {:.1} s | {} | {} | {:.2} | {:.2} | {:.2} | {} | {} |",
                f.horizon_s,
                f.backend,
                f.critic.name(),
                f.mpc,
                f.rql,
                f.sql,
                yn(f.rql_le_mpc),
                yn(f.sql_le_rql)
            );
        }
    }
    if !r.replay.is_empty() {
        let _ = writeln!(
            s,
            "\n### Replay over `{}` (identical states for every backend)\n",
            r.replay[0].dataset
        );
        let _ = writeln!(s, "| horizon | controller | backend | states | p50 | p95 | max | gap mean | gap max | best | statuses |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        for g in &r.replay {
            for (b, x) in &g.backends {
                let _ = writeln!(
                    s,
                    "| {:.1} s | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.1e} | {:.1e} | {} | {} |",
                    g.horizon_s, g.controller, b, g.states, x.latency_s.median * 1e3, x.latency_s.p95 * 1e3, x.latency_s.max * 1e3, x.gap_mean, x.gap_max, x.best_count, fmt_status(&x.status_counts)
                );
            }
        }
    }
    s
}

/// Compares report `b` against report `a`: latency ratios, cost differences, new failures.
pub fn compare(a: &Report, b: &Report) -> (String, usize) {
    let mut s = String::new();
    let key = |g: &Group| {
        (
            g.controller,
            g.backend.clone(),
            format!("{:.3}", g.horizon_s),
            g.critic,
        )
    };
    let ga: BTreeMap<_, _> = a.groups.iter().map(|g| (key(g), g)).collect();
    let gb: BTreeMap<_, _> = b.groups.iter().map(|g| (key(g), g)).collect();
    let _ = writeln!(s, "## `{}` → `{}`\n", a.name, b.name);
    let _ = writeln!(
        s,
        "Ratios are B / A (latency > 1: B slower); Δ are B − A.\n"
    );
    let _ = writeln!(s, "| horizon | controller | critic | backend | p50 ratio | p95 ratio | sgm ratio | Δ cost mean | Δ success | new failures |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let bad = ["failed", "iteration-limit", "evaluation-limit"];
    let mut regressions = 0;
    for (k, x) in &ga {
        let Some(y) = gb.get(k) else {
            let _ = writeln!(
                s,
                "| {} s | {} | {} | {} | missing in B | | | | | |",
                k.2,
                k.0,
                k.3.name(),
                k.1
            );
            regressions += 1;
            continue;
        };
        let count = |g: &Group| -> u64 {
            g.status_counts
                .iter()
                .filter(|(k, _)| bad.contains(&k.as_str()) || k.starts_with("error"))
                .map(|(_, v)| v)
                .sum::<u64>()
                + g.fallbacks
        };
        let new_fail = count(y) as i64 - count(x) as i64;
        if new_fail > 0 {
            regressions += 1;
        }
        let _ = writeln!(
            s,
            "| {} s | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:+.4} | {:+.2} | {} |",
            k.2,
            k.0,
            k.3.name(),
            k.1,
            y.latency_s.p50 / x.latency_s.p50,
            y.latency_s.p95 / x.latency_s.p95,
            y.latency_s.shifted_geometric_mean / x.latency_s.shifted_geometric_mean,
            y.accumulated_cost.mean - x.accumulated_cost.mean,
            y.success_rate - x.success_rate,
            if new_fail > 0 {
                format!("+{new_fail}")
            } else {
                "none".into()
            }
        );
    }
    for k in gb.keys().filter(|k| !ga.contains_key(*k)) {
        let _ = writeln!(
            s,
            "| {} s | {} | {} | {} | new in B | | | | | |",
            k.2,
            k.0,
            k.3.name(),
            k.1
        );
    }
    (s, regressions)
}
