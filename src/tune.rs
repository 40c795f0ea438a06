//! `mpcrl tune`: the protocol for each horizon (and prediction step), accumulated cost against
//! per-step latency per controller and backend, the Pareto front, and the horizon recommended
//! under a latency budget.

use std::io;
use std::path::{Path, PathBuf};

use crate::actor::Controller;
use crate::config::ExperimentConfig;
use crate::error::{HarnessError, InputError};
use crate::experiment::{self, RunOptions};
use crate::io::write_atomic;
use crate::output::{at, pretty};
use crate::report::{self, manifest};
use crate::results::report::Report;
use crate::results::tune::{Tune, TunePoint};
use crate::results::CriticMode;

/// The default experiment of `mpcrl tune` (`experiments/tune.toml`), embedded.
pub const TUNE_TOML: &str = include_str!("../experiments/tune.toml");

/// Options.
pub struct TuneOptions {
    /// Horizons [s].
    pub horizons: Vec<f64>,
    /// Prediction steps [s].
    pub pred_steps: Vec<f64>,
    /// Budget on the p95 latency [s].
    pub latency_budget: f64,
    /// Output folder.
    pub out: PathBuf,
    /// Parallel episodes.
    pub jobs: usize,
    /// The experiment file's digest.
    pub experiment_digest: Option<crate::environment::FileDigest>,
    /// Shard.
    pub shard: Option<(usize, usize)>,
    /// Where progress lines go (the library prints nothing itself; None: nowhere).
    pub progress: Option<fn(&str)>,
}

/// The folder of the point (prediction step `p`, horizon `h`) under the sweep's output.
fn point_folder(p: f64, h: f64) -> String {
    format!(
        "p{}ms-h{}ms",
        crate::config::horizon_ms(p),
        crate::config::horizon_ms(h)
    )
}

/// The most (prediction step, horizon) points a sweep may have.
pub const MAX_POINTS: usize = 10_000;

/// The experiments of a sweep, each checked before any is run.
pub struct Sweep {
    /// (prediction step, horizon, experiment) of every point whose horizon is a whole number of
    /// prediction steps.
    pub points: Vec<(f64, f64, ExperimentConfig)>,
    /// The points left out ("H s at P s": not a whole number of prediction steps).
    pub skipped: Vec<String>,
}

/// The sweep of `o` over `base`: refused when no horizon is a whole number of prediction steps,
/// when a point is refused as an experiment, or when the sweep has more than [`MAX_POINTS`]
/// points or plans more than [`crate::config::MAX_EPISODES`] episodes.
pub fn sweep(
    base: &ExperimentConfig,
    origin: &str,
    o: &TuneOptions,
) -> Result<Sweep, HarnessError> {
    let field = |f: &str, m: String| HarnessError::from(InputError::field(origin, f, m));
    let points = o.pred_steps.len() * o.horizons.len();
    if points > MAX_POINTS {
        return Err(field(
            "horizons",
            format!("{points} (prediction step, horizon) points, above the limit of {MAX_POINTS}"),
        ));
    }
    let mut list = Vec::new();
    let mut skipped = Vec::new();
    let mut folders = std::collections::BTreeSet::new();
    for &p in &o.pred_steps {
        for &h in &o.horizons {
            // each point has a folder of its own (named by whole milliseconds)
            if !folders.insert(point_folder(p, h)) {
                return Err(field(
                    "horizons",
                    format!(
                        "the point {h} s at {p} s is listed twice, or shares its folder `{}` with another (points are told apart by whole milliseconds)",
                        point_folder(p, h)
                    ),
                ));
            }
            let n = (h / p).round();
            if n < 1.0 || (n * p - h).abs() > 1e-9 * h.max(1.0) {
                skipped.push(format!("{h} s at {p} s"));
                continue;
            }
            let mut c = base.clone();
            c.horizons_s = vec![h];
            c.pred_step = p;
            c.replay = None;
            c.probe_every = 0;
            c.pretrained_backends.clear();
            c.name = format!("{}-tune", base.name);
            c.check(&format!("{origin} (horizon {h} s, pred_step {p} s)"))?;
            list.push((p, h, c));
        }
    }
    if list.is_empty() {
        return Err(field(
            "horizons",
            format!(
                "no horizon is a whole number of prediction steps ({}), so nothing would run",
                skipped.join(", ")
            ),
        ));
    }
    let episodes: f64 = list
        .iter()
        .map(|(_, _, c)| {
            (c.controllers.len() * c.backends.len() * c.starts.len()) as f64 * c.runs as f64 * 2.0
        })
        .sum();
    if episodes > crate::config::MAX_EPISODES as f64 {
        return Err(field(
            "horizons",
            format!(
                "the sweep of {} points plans {episodes:.0} episodes, above the limit of {}",
                list.len(),
                crate::config::MAX_EPISODES
            ),
        ));
    }
    Ok(Sweep {
        points: list,
        skipped,
    })
}

/// Runs the sweep over `base` (its horizons and replay section are replaced).
pub fn run(
    base: &ExperimentConfig,
    origin: &str,
    o: &TuneOptions,
) -> Result<Option<Tune>, HarnessError> {
    let mut points = Vec::new();
    let mut episodes = 0;
    let sw = sweep(base, origin, o)?;
    if let (false, Some(say)) = (sw.skipped.is_empty(), o.progress) {
        say(&format!(
            "tune: skipped, not a whole number of prediction steps: {}",
            sw.skipped.join(", ")
        ));
    }
    for (p, h, c) in sw.points {
        {
            let out = o.out.join(point_folder(p, h));
            let data = experiment::run(
                &c,
                &RunOptions {
                    out,
                    jobs: o.jobs,
                    progress: crate::progress::silent(),
                    origin: origin.to_string(),
                    shard: o.shard,
                    experiment_digest: o.experiment_digest.clone(),
                    reuse_only: false,
                },
            )?;
            episodes += data.episodes.len();
            if o.shard.is_some() {
                continue;
            }
            let report = crate::report::build(&data, o.jobs)?;
            push_points(&mut points, &report, p, h);
        }
    }
    if o.shard.is_some() {
        return Ok(None);
    }
    mark_pareto(&mut points);
    let best = |f: &dyn Fn(&TunePoint) -> bool| {
        points
            .iter()
            .filter(|p| p.latency_p95_s <= o.latency_budget && f(p))
            .min_by(|a, b| a.cost_mean.total_cmp(&b.cost_mean))
            .cloned()
    };
    let recommended = best(&|_| true);
    let recommended_per_controller = Controller::ALL
        .iter()
        .filter_map(|c| best(&|p| p.controller == *c))
        .collect();
    Ok(Some(Tune {
        latency_budget_s: o.latency_budget,
        points,
        recommended,
        recommended_per_controller,
        episodes,
        environment: crate::environment::environment(o.jobs),
        provenance: crate::environment::Provenance {
            experiment: o.experiment_digest.clone(),
            ..Default::default()
        },
    }))
}

/// Appends to `points` the point (prediction step `p`, horizon `h`) of each group of `report`
/// without a critic or with an online one (none on the Pareto front yet).
fn push_points(points: &mut Vec<TunePoint>, report: &Report, p: f64, h: f64) {
    for g in report
        .groups
        .iter()
        .filter(|g| matches!(g.critic, CriticMode::None | CriticMode::Online))
    {
        points.push(TunePoint {
            controller: g.controller,
            backend: g.backend,
            horizon_s: h,
            pred_step: p,
            horizon_steps: g.horizon_steps,
            cost_mean: g.accumulated_cost.mean,
            latency_p50_s: g.latency_s.p50,
            latency_p95_s: g.latency_s.p95,
            latency_p99_s: g.latency_s.p99,
            latency_max_s: g.latency_s.max,
            dt_s: g.deadline_s,
            deadline_misses: g.deadline_misses,
            steps: g.latency_s.n,
            stabilised_fraction: g.stabilised as f64 / g.episodes as f64,
            success_rate: g.success_rate,
            pareto: false,
        });
    }
}

/// Marks the points no other point dominates in (p95 latency, mean cost).
fn mark_pareto(points: &mut [TunePoint]) {
    for i in 0..points.len() {
        let (a, b) = (&points[i].latency_p95_s, &points[i].cost_mean);
        let dominated = points.iter().any(|q| {
            q.latency_p95_s <= *a && q.cost_mean <= *b && (q.latency_p95_s < *a || q.cost_mean < *b)
        });
        points[i].pareto = !dominated;
    }
}

/// Writes `out/tune.json`, `out/tune.md`, `out/tune.svg` and `out/report.html` of a sweep;
/// returns the Markdown.
pub fn write(t: &Tune, out: &Path) -> io::Result<String> {
    let md = report::tune::markdown(t);
    let json = pretty(t)?;
    manifest::begin(out, "tune").map_err(|e| at(out, e))?;
    write_atomic(&out.join("tune.json"), json.as_bytes())?;
    write_atomic(&out.join("tune.md"), md.as_bytes())?;
    let svg = out.join("tune.svg");
    crate::figures::tune::tune(t, &svg).map_err(|e| io::Error::other(e.to_string()))?;
    let note = report::timing_note(t.environment.jobs);
    let page = report::html::write(
        out,
        &report::html::Page {
            title: "mpcrl tune: cost against latency per horizon".into(),
            markdown: &md,
            figures: vec![svg.clone()],
            environment: &t.environment,
            provenance: &t.provenance,
            timing_note: &note,
        },
    )
    .map_err(|e| at(out, e))?;
    let files = [out.join("tune.json"), out.join("tune.md"), svg, page];
    manifest::seal(out, "tune", &files).map_err(|e| at(out, e))?;
    Ok(md)
}

/// `mpcrl tune` as one call: locks `o.out` (shared between shards), runs [`run`] and, unless
/// this is a shard, writes the set ([`write`]). Returns the result and its Markdown (None for
/// a shard).
pub fn run_into(
    cfg: &ExperimentConfig,
    origin: &str,
    o: &TuneOptions,
) -> Result<Option<(Tune, String)>, HarnessError> {
    let _lock = crate::lock::take_job(&o.out, "tune", o.shard, o.progress)?;
    let Some(t) = run(cfg, origin, o)? else {
        return Ok(None);
    };
    let md = write(&t, &o.out).map_err(HarnessError::written)?;
    Ok(Some((t, md)))
}
