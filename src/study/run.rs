//! Running a study: every setting's experiment (degenerate ones listed, not run), the cells of
//! the claims, and the claims across the settings.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::degenerate_reason;
use super::execute::{episodes_csv, horizon_pairs, run_experiment, run_setting};
use crate::actor::Controller;
use crate::claims::{self, Cell, ClaimOptions, Claims};
use crate::config::study::primary::PrimaryConfig;
use crate::config::study::StudyConfig;
use crate::config::ExperimentConfig;
use crate::error::HarnessError;
use crate::results::study::{
    BaselineKind, BaselineRow, Setting, SettingResult, SettingStatus, Study,
};
use crate::results::RunData;
use crate::stats::{cluster_bootstrap, Interval};

/// Options of a study run.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Parallel episodes.
    pub jobs: usize,
    /// Where progress lines go (the library prints nothing itself; None: nowhere).
    pub progress: Option<fn(&str)>,
    /// Where what the user should read now goes even without progress lines (a stale lock
    /// taken over; None: nowhere).
    pub notes: Option<fn(&str)>,
    /// Shard `i` of `n` (0-based): episodes only, no aggregation.
    pub shard: Option<(usize, usize)>,
    /// Where the study file came from.
    pub origin: String,
    /// Its digest.
    pub digest: crate::environment::FileDigest,
}

/// The cell of a setting's run: per controller, its episodes keyed by (start, seed).
pub fn cell_of(label: &str, data: &RunData, horizon_s: f64) -> Cell {
    let mut cell = Cell {
        label: label.to_string(),
        horizon_s,
        ..Cell::default()
    };
    for e in data.episodes.iter().filter(|e| e.in_groups()) {
        cell.add(
            e.start,
            &e.result,
            crate::episode::stabilisation_time(&e.result),
        );
    }
    cell
}

/// The mean accumulated cost of each controller of a cell, with two-level intervals.
fn cost_means(cell: &Cell, o: &ClaimOptions, seed: u64) -> [Interval; 3] {
    let one = |ctl: Controller, k: u64| {
        let mut by_start: BTreeMap<usize, Vec<Vec<f64>>> = BTreeMap::new();
        for ((start, _), m) in cell.episodes.get(&ctl).into_iter().flatten() {
            by_start.entry(*start).or_default().push(vec![m.cost]);
        }
        let clusters: Vec<Vec<Vec<f64>>> = by_start.into_values().collect();
        cluster_bootstrap(
            &clusters,
            &[&|v: &[f64]| v[0]],
            o.bootstrap,
            seed + k,
            o.alpha,
        )[0]
    };
    [
        one(Controller::Mpc, 0),
        one(Controller::Rql, 1),
        one(Controller::Sql, 2),
    ]
}

/// Episodes of MPC, RQL and SQL in `cell` that stabilised, out of their episodes (zero for a
/// controller with none).
fn stabilised_counts(cell: &Cell) -> [[usize; 2]; 3] {
    let mut out = [[0; 2]; 3];
    for (k, ctl) in [Controller::Mpc, Controller::Rql, Controller::Sql]
        .iter()
        .enumerate()
    {
        if let Some(m) = cell.episodes.get(ctl) {
            let won = m.values().filter(|e| e.stabilised == 1.0).count();
            out[k] = [won, m.len()];
        }
    }
    out
}

/// The family of every claim in a study.
pub const STUDY_FAMILY: &str = "one claim across every tested setting of the study (the horizon claims: across every pair of tested settings that differ only in the horizon, shortest against longest); degenerate and unreliable settings are in no family";

/// `mpcrl study` as one call: locks `opts.out` (shared between shards), runs the study
/// ([`run`]) and, unless this is a shard, writes its files ([`super::write`]). Returns the
/// study and its Markdown (None for a shard).
pub fn run_into(
    c: &StudyConfig,
    opts: &StudyOptions,
) -> Result<Option<(Study, String)>, HarnessError> {
    let _lock = crate::lock::take_job(&opts.out, "study", opts.shard, opts.notes)?;
    let Some(st) = run(c, opts)? else {
        return Ok(None);
    };
    let md = super::write(&st, &opts.out).map_err(HarnessError::written)?;
    Ok(Some((st, md)))
}

/// Runs (or resumes) every setting; `None` for a shard (its episodes are written, nothing else).
pub fn run(c: &StudyConfig, opts: &StudyOptions) -> Result<Option<Study>, HarnessError> {
    let t0 = std::time::Instant::now();
    let (base, base_origin, base_digest) = base_experiment(c)?;
    c.check_size(&opts.origin)?;
    let primary = c.primary_config()?;
    let settings = c.settings_with(&primary);
    let ctx = StudyRun {
        c,
        opts,
        base_setting: c.base_setting(),
        base_origin,
        base_digest,
        o: ClaimOptions {
            bootstrap: c.bootstrap,
            seed: c.bootstrap_seed,
            alpha: c.thresholds.alpha,
        },
    };
    let planned = ctx.plan(&base, &settings)?;
    let mut g = Gathered::default();
    // the critic is chosen before any primary test runs, on episodes of its own
    let selection = ctx.run_search(&mut g, &base, &primary)?;
    for (k, (s, (exp, n))) in settings.iter().zip(planned).enumerate() {
        ctx.run_one(&mut g, (k, settings.len()), s, &exp, n)?;
    }
    let baseline_runs = ctx.run_baselines(&mut g, &base, &primary)?;
    let robot_draws = primary.robot_runs.as_ref().map(|d| d.load()).transpose()?;
    let variant_runs = ctx.run_variants(
        &mut g,
        &base,
        &primary,
        selection.as_ref(),
        robot_draws.as_ref(),
    )?;
    if opts.shard.is_some() {
        return Ok(None);
    }
    let primary_config = primary.clone();
    let ids = primary.settings().map(|s| s.id());
    let mut primary = super::primary::analyse(&primary, c.bootstrap_seed, ids, &|id| {
        g.cell_for(id)
            .unwrap_or_else(|| Err(format!("setting {id} was not run")))
    });
    primary.variants = variant_runs
        .into_iter()
        .map(|v| v.analyse(&primary_config, c.bootstrap_seed))
        .collect();
    primary.critic_selection = selection;
    primary.robot_draws = robot_draws;
    primary.baselines.extend(baseline_rows(
        &g,
        &baseline_runs,
        &primary_config,
        c.bootstrap_seed,
    ));
    let claims = ctx.claims(g.cells, &g.results);
    let episodes_csv = episodes_csv(g.csv_rows)?;
    Ok(Some(Study {
        config: c.clone(),
        environment: crate::environment::environment(opts.jobs),
        provenance: crate::environment::Provenance {
            experiment: Some(opts.digest.clone()),
            datasets: Vec::new(),
            problems: vec![ctx.base_digest],
        },
        starts: c.starts.clone().unwrap_or_else(|| base.starts.clone()),
        base_dt: base.dt,
        settings: g.results,
        primary: Some(primary),
        exploratory: claims,
        wall_s: t0.elapsed().as_secs_f64(),
        counts: g.counts,
        episodes_csv,
    }))
}

/// A baseline's metrics per controller, per (start, seed).
type BaselineMetrics = super::baselines::ByController;

/// Per setting id, each baseline's kind and metrics.
type BaselineRuns = Vec<(String, Vec<(BaselineKind, BaselineMetrics)>)>;

/// The study's base experiment (the paper's, or the file it names), its origin and digest.
fn base_experiment(
    c: &StudyConfig,
) -> Result<(ExperimentConfig, String, crate::environment::FileDigest), HarnessError> {
    Ok(if c.base == "paper" {
        ExperimentConfig::source(None)?
    } else {
        ExperimentConfig::source(Some(std::path::Path::new(&c.base)))?
    })
}

/// The baselines' rows at every setting of `baseline_runs` that has a cell in `g`, in order
/// (bootstrap of `primary`, seeds from `bootstrap_seed`).
fn baseline_rows(
    g: &Gathered,
    baseline_runs: &BaselineRuns,
    primary: &PrimaryConfig,
    bootstrap_seed: u64,
) -> Vec<BaselineRow> {
    let mut out = Vec::new();
    for (id, runs) in baseline_runs {
        if let Some((_, cell)) = g
            .results
            .iter()
            .position(|r| &r.id == id)
            .and_then(|k| g.cells.iter().find(|(r, _)| *r == k))
        {
            out.extend(super::baselines::rows(
                cell,
                runs,
                (primary.bootstrap, bootstrap_seed + 77, primary.alpha),
            ));
        }
    }
    out
}

/// What every setting's run shares: the study, its options, the base and the claims' options.
pub(super) struct StudyRun<'a> {
    /// The study file.
    pub(super) c: &'a StudyConfig,
    /// The run's options.
    pub(super) opts: &'a StudyOptions,
    /// The base setting (the first value of every axis).
    base_setting: Setting,
    /// Where the base experiment came from.
    base_origin: String,
    /// The base experiment's digest.
    pub(super) base_digest: crate::environment::FileDigest,
    /// Bootstrap and level of the claims.
    o: ClaimOptions,
}

/// What the settings' runs gather, in the settings' order.
#[derive(Default)]
pub(super) struct Gathered {
    /// Per setting run (or listed), its result.
    pub(super) results: Vec<SettingResult>,
    /// The tested settings' cells, each with its index into `results`.
    pub(super) cells: Vec<(usize, Cell)>,
    /// Every episode's row of episodes.csv, the setting id in front.
    pub(super) csv_rows: Vec<Vec<String>>,
    /// Episodes computed and reused.
    pub(super) counts: crate::results::RunCounts,
}

/// Why the setting `id` is in no verdict: only `share` of its solves verified.
pub(super) fn unreliable(id: &str, share: f64) -> String {
    format!(
        "setting {id} is unreliable: {:.1} % of its solves verified",
        100.0 * share
    )
}

impl Gathered {
    /// The cell of the setting `id` when it was tested, else why not (None: not run).
    pub(super) fn cell_for(&self, id: &str) -> Option<Result<Cell, String>> {
        let k = self.results.iter().position(|r| r.id == id)?;
        Some(match &self.results[k].status {
            SettingStatus::Tested => Ok(self
                .cells
                .iter()
                .find(|(r, _)| *r == k)
                .map(|(_, c)| c.clone())
                .expect("a tested setting has its cell")),
            SettingStatus::Degenerate { reason } => {
                Err(format!("setting {id} is degenerate: {reason}"))
            }
            SettingStatus::Unreliable { verified, .. } => Err(unreliable(id, *verified)),
        })
    }
}

impl StudyRun<'_> {
    /// Where setting `s`'s experiment came from (for errors).
    fn origin_of(&self, s: &Setting) -> String {
        format!(
            "{} (setting {}, base {})",
            self.opts.origin,
            s.id(),
            self.base_origin
        )
    }

    /// Every setting's experiment and N, each checked (plan size, kept steps, pred_step against
    /// dt) before any runs.
    fn plan(
        &self,
        base: &ExperimentConfig,
        settings: &[Setting],
    ) -> Result<Vec<(ExperimentConfig, usize)>, HarnessError> {
        let mut planned = Vec::with_capacity(settings.len());
        for s in settings {
            let e = self.c.experiment(base, s);
            e.check(&self.origin_of(s))?;
            let n = crate::problem::horizon_steps(
                &self.origin_of(s),
                None,
                Some(s.horizon),
                s.pred_step,
            )?;
            planned.push((e, n));
        }
        Ok(planned)
    }

    /// Setting `s`'s result before it runs (experiment `exp`, N `n`): tested, nothing measured.
    fn new_result(&self, s: &Setting, exp: &ExperimentConfig, n: usize) -> SettingResult {
        SettingResult {
            id: s.id(),
            change: s.change_from(&self.base_setting),
            setting: *s,
            horizon_steps: n,
            status: SettingStatus::Tested,
            cost: [Interval::empty(); 3],
            verified_share: f64::NAN,
            episodes: 0,
            starts: exp.starts.len(),
            stabilised: [[0; 2]; 3],
        }
    }

    /// Lists setting `s` (number `k` of `total`, experiment `exp`, N `n`) as degenerate or runs
    /// it, adding what it gives to `g` (a shard's setting adds its counts only).
    fn run_one(
        &self,
        g: &mut Gathered,
        (k, total): (usize, usize),
        s: &Setting,
        exp: &ExperimentConfig,
        n: usize,
    ) -> Result<(), HarnessError> {
        let c = self.c;
        let mut result = self.new_result(s, exp, n);
        if let Some(reason) = degenerate_reason(n, &exp.weights) {
            if let Some(say) = self.opts.progress {
                say(&format!(
                    "study: setting {}/{} {} is degenerate, not run: {reason}",
                    k + 1,
                    total,
                    s.id()
                ));
            }
            result.status = SettingStatus::Degenerate { reason };
            g.results.push(result);
            return Ok(());
        }
        if let Some(say) = self.opts.progress {
            say(&format!(
                "study: setting {}/{} {} ({})",
                k + 1,
                total,
                s.id(),
                s.change_from(&self.base_setting)
            ));
        }
        let Some((cell, episodes, share)) = run_setting(
            self.opts,
            (&s.id(), s.horizon),
            exp,
            &self.base_digest,
            &mut g.counts,
            &mut g.csv_rows,
            &self.origin_of(s),
        )?
        else {
            return Ok(());
        };
        result.cost = cost_means(
            &cell,
            &self.o,
            c.bootstrap_seed.wrapping_add(1000 * k as u64),
        );
        result.verified_share = share;
        result.episodes = episodes;
        result.stabilised = stabilised_counts(&cell);
        if share
            .partial_cmp(&c.thresholds.min_verified)
            .is_none_or(|o| o.is_lt())
        {
            result.status = SettingStatus::Unreliable {
                verified: share,
                min_verified: c.thresholds.min_verified,
            };
        } else {
            g.cells.push((g.results.len(), cell));
        }
        g.results.push(result);
        Ok(())
    }

    /// Runs the primary analysis's baselines at each of its tested settings (listed apart from
    /// the settings, in no claim); per setting id, each baseline's metrics (none for a shard).
    fn run_baselines(
        &self,
        g: &mut Gathered,
        base: &ExperimentConfig,
        primary: &PrimaryConfig,
    ) -> Result<BaselineRuns, HarnessError> {
        let mut out = Vec::new();
        let Some(b) = &primary.baselines else {
            return Ok(out);
        };
        for s in primary.settings() {
            let id = s.id();
            let tested = g
                .results
                .iter()
                .any(|r| r.id == id && matches!(r.status, SettingStatus::Tested));
            if !tested && self.opts.shard.is_none() {
                continue;
            }
            let mut runs = Vec::new();
            for p in super::baselines::plan(b, &id, &self.c.experiment(base, &s)) {
                let origin = format!("{} (baseline {})", self.opts.origin, p.id);
                p.experiment.check(&origin)?;
                if let Some(say) = self.opts.progress {
                    say(&format!("study: baseline {}", p.id));
                }
                if let Some(data) = run_experiment(
                    self.opts,
                    &p.id,
                    &p.experiment,
                    &self.base_digest,
                    &mut g.counts,
                    &mut g.csv_rows,
                    &origin,
                )? {
                    runs.push((p.kind, super::baselines::metrics(p.kind, &data)));
                }
            }
            out.push((id, runs));
        }
        Ok(out)
    }

    /// The claims across the tested settings' `cells` (with their `results`).
    fn claims(&self, cells: Vec<(usize, Cell)>, results: &[SettingResult]) -> Claims {
        let pairs = horizon_pairs(&cells, results);
        let long_s = self
            .c
            .axes
            .horizon
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let cell_list: Vec<Cell> = cells.into_iter().map(|(_, c)| c).collect();
        claims::evaluate(&cell_list, &pairs, long_s, &self.o, STUDY_FAMILY)
    }
}
