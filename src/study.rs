//! `mpcrl study`: how the paper's claim depends on the settings the paper leaves open.
//!
//! A study file (`experiments/sensitivity.toml`) names a base experiment and, per axis, the values
//! to try: critic features (15 / 5), the TD solve (a ridge λ toward ϑ⁻, or weights bounded to a
//! box), the buffer size M, the action weights of R (0: semi-definite, or small and positive),
//! the episode length, the prediction step and the horizon. The first value of each axis is the
//! base. A *one-at-a-time* design (the default) varies one axis at a time from the base; a *full*
//! design runs every combination.
//!
//! Each setting is an experiment (MPC, RQL and SQL with an online critic, on one backend), run by
//! [`crate::experiment::run`] into `OUT/<setting id>/` — resumable, and shardable with `--shard`
//! like `mpcrl run`. For each setting the study gives the mean accumulated cost of each
//! controller with a 95 % percentile-bootstrap interval over its starts × runs, the paired
//! differences RQL − MPC and SQL − RQL over episodes matched by (start, seed) with their
//! intervals, and a verdict per difference: the ordering *holds* (the interval lies below 0),
//! *fails* (above 0) or is *undecided* (it contains 0).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::actor::Controller;
use crate::cost::Features;
use crate::error::HarnessError;
use crate::experiment::{ExperimentConfig, RunOptions};
use crate::problem::InputError;

/// How the TD problem of the critic is solved.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CriticSolve {
    /// A ridge of λ toward the previous weights (`{ ridge = 100.0 }`).
    Ridge(f64),
    /// Weights bounded to [0, 1000], rcognita's (`"bounded"`).
    Bounded,
}

impl CriticSolve {
    fn label(self) -> String {
        match self {
            CriticSolve::Ridge(l) => format!("ridge {l}"),
            CriticSolve::Bounded => "bounded [0, 1000]".into(),
        }
    }
}

/// The values tried per axis; the first of each is the base.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// Critic features.
    pub critic_features: Vec<Features>,
    /// TD solve.
    pub critic_solve: Vec<CriticSolve>,
    /// Buffer size M.
    pub critic_buffer: Vec<usize>,
    /// The weight of v² and of ω² in R (0: R only semi-definite).
    pub action_weight: Vec<f64>,
    /// Episode length [s].
    pub duration: Vec<f64>,
    /// Prediction step h [s] (a multiple of the control period).
    pub pred_step: Vec<f64>,
    /// Horizon [s].
    pub horizon: Vec<f64>,
}

/// Which combinations of the axes run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Design {
    /// The base, then each axis's other values with the rest at the base.
    OneAtATime,
    /// Every combination.
    Full,
}

/// A study file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyConfig {
    /// The experiment file the settings vary (`paper`: the embedded experiments/paper.toml).
    pub base: String,
    /// The backend every setting runs on.
    pub backend: mpcrl_solvers::BackendKind,
    /// Seeded runs per start (replaces the base's).
    pub runs: usize,
    /// The design.
    pub design: Design,
    /// Bootstrap resamples.
    pub bootstrap: usize,
    /// Seed of the bootstrap.
    pub bootstrap_seed: u64,
    /// The axes.
    pub axes: Axes,
}

/// One combination of the axes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    /// Critic features.
    pub critic_features: Features,
    /// TD solve.
    pub critic_solve: CriticSolve,
    /// Buffer size M.
    pub critic_buffer: usize,
    /// Action weight of R.
    pub action_weight: f64,
    /// Episode length [s].
    pub duration: f64,
    /// Prediction step [s].
    pub pred_step: f64,
    /// Horizon [s].
    pub horizon: f64,
}

impl Setting {
    /// A file-name-safe id, e.g. `f15-ridge100-m10-a0-t20-h0.1-H1.2`.
    pub fn id(&self) -> String {
        let f = self.critic_features.len();
        let solve = match self.critic_solve {
            CriticSolve::Ridge(l) => format!("ridge{l}"),
            CriticSolve::Bounded => "bounded".into(),
        };
        format!(
            "f{f}-{solve}-m{}-a{}-t{}-h{}-H{}",
            self.critic_buffer, self.action_weight, self.duration, self.pred_step, self.horizon
        )
    }

    /// What differs from `base`, in words ("base" when nothing does).
    pub fn change_from(&self, base: &Setting) -> String {
        let mut d = Vec::new();
        if self.critic_features != base.critic_features {
            d.push(format!("{} features", self.critic_features.len()));
        }
        if self.critic_solve != base.critic_solve {
            d.push(self.critic_solve.label());
        }
        if self.critic_buffer != base.critic_buffer {
            d.push(format!("M = {}", self.critic_buffer));
        }
        if self.action_weight != base.action_weight {
            d.push(format!("action weights {}", self.action_weight));
        }
        if self.duration != base.duration {
            d.push(format!("{} s episodes", self.duration));
        }
        if self.pred_step != base.pred_step {
            d.push(format!("h = {} s", self.pred_step));
        }
        if self.horizon != base.horizon {
            d.push(format!("horizon {} s", self.horizon));
        }
        if d.is_empty() {
            "base".into()
        } else {
            d.join(", ")
        }
    }
}

/// The most settings a study's design may have.
pub const MAX_SETTINGS: usize = 10_000;

impl StudyConfig {
    /// Parses and checks a study file; `origin` names it in errors.
    pub fn parse(origin: &str, text: &str) -> Result<Self, InputError> {
        let c: StudyConfig = toml::from_str(text).map_err(|e| InputError::Syntax {
            path: origin.to_string(),
            msg: e.to_string(),
        })?;
        let err = |f: &str, m: String| Err(InputError::field(origin, f, m));
        let a = &c.axes;
        for (name, n) in [
            ("axes.critic_features", a.critic_features.len()),
            ("axes.critic_solve", a.critic_solve.len()),
            ("axes.critic_buffer", a.critic_buffer.len()),
            ("axes.action_weight", a.action_weight.len()),
            ("axes.duration", a.duration.len()),
            ("axes.pred_step", a.pred_step.len()),
            ("axes.horizon", a.horizon.len()),
        ] {
            if n == 0 {
                return err(name, "must list at least one value (the base)".into());
            }
        }
        if a.action_weight
            .iter()
            .any(|w| !(w.is_finite() && *w >= 0.0))
        {
            return err("axes.action_weight", "must be finite and ≥ 0".into());
        }
        if let Some(CriticSolve::Ridge(l)) = a
            .critic_solve
            .iter()
            .find(|s| matches!(s, CriticSolve::Ridge(l) if !(l.is_finite() && *l > 0.0)))
        {
            return err("axes.critic_solve", format!("a ridge must be > 0, got {l}"));
        }
        if c.runs == 0 || c.runs > 1000 {
            return err("runs", format!("must lie in 1 ..= 1000, got {}", c.runs));
        }
        if !(100..=1_000_000).contains(&c.bootstrap) {
            return err(
                "bootstrap",
                format!("must lie in 100 ..= 1000000, got {}", c.bootstrap),
            );
        }
        c.check_size(origin)?;
        Ok(c)
    }

    /// The number of settings of the design, counted without listing them.
    pub fn size(&self) -> f64 {
        let a = &self.axes;
        let lens = [
            a.critic_features.len(),
            a.critic_solve.len(),
            a.critic_buffer.len(),
            a.action_weight.len(),
            a.duration.len(),
            a.pred_step.len(),
            a.horizon.len(),
        ];
        match self.design {
            Design::Full => lens.iter().map(|&n| n as f64).product(),
            Design::OneAtATime => 1.0 + lens.iter().map(|&n| n as f64 - 1.0).sum::<f64>(),
        }
    }

    /// Refuses a design of more than [`MAX_SETTINGS`] settings (checked again when `--full`
    /// switches the design after parsing).
    pub fn check_size(&self, origin: &str) -> Result<(), InputError> {
        let n = self.size();
        if n > MAX_SETTINGS as f64 {
            return Err(InputError::field(
                origin,
                "axes",
                format!("the design has {n:.0} settings, above the limit of {MAX_SETTINGS}"),
            ));
        }
        Ok(())
    }

    /// The base setting (the first value of every axis).
    pub fn base_setting(&self) -> Setting {
        let a = &self.axes;
        Setting {
            critic_features: a.critic_features[0],
            critic_solve: a.critic_solve[0],
            critic_buffer: a.critic_buffer[0],
            action_weight: a.action_weight[0],
            duration: a.duration[0],
            pred_step: a.pred_step[0],
            horizon: a.horizon[0],
        }
    }

    /// The settings of the design, the base first.
    pub fn settings(&self) -> Vec<Setting> {
        let a = &self.axes;
        let base = self.base_setting();
        let mut out = vec![base];
        match self.design {
            Design::OneAtATime => {
                out.extend(a.critic_features[1..].iter().map(|&v| Setting {
                    critic_features: v,
                    ..base
                }));
                out.extend(a.critic_solve[1..].iter().map(|&v| Setting {
                    critic_solve: v,
                    ..base
                }));
                out.extend(a.critic_buffer[1..].iter().map(|&v| Setting {
                    critic_buffer: v,
                    ..base
                }));
                out.extend(a.action_weight[1..].iter().map(|&v| Setting {
                    action_weight: v,
                    ..base
                }));
                out.extend(a.duration[1..].iter().map(|&v| Setting {
                    duration: v,
                    ..base
                }));
                out.extend(a.pred_step[1..].iter().map(|&v| Setting {
                    pred_step: v,
                    ..base
                }));
                out.extend(
                    a.horizon[1..]
                        .iter()
                        .map(|&v| Setting { horizon: v, ..base }),
                );
            }
            Design::Full => {
                out.clear();
                for &critic_features in &a.critic_features {
                    for &critic_solve in &a.critic_solve {
                        for &critic_buffer in &a.critic_buffer {
                            for &action_weight in &a.action_weight {
                                for &duration in &a.duration {
                                    for &pred_step in &a.pred_step {
                                        for &horizon in &a.horizon {
                                            out.push(Setting {
                                                critic_features,
                                                critic_solve,
                                                critic_buffer,
                                                action_weight,
                                                duration,
                                                pred_step,
                                                horizon,
                                            });
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }

    /// The experiment of one setting, from the base experiment.
    pub fn experiment(&self, base: &ExperimentConfig, s: &Setting) -> ExperimentConfig {
        let mut c = base.clone();
        c.name = s.id();
        c.controllers = vec![Controller::Mpc, Controller::Rql, Controller::Sql];
        c.backends = vec![self.backend];
        c.horizons_s = vec![s.horizon];
        c.pred_step = s.pred_step;
        c.duration = s.duration;
        c.runs = self.runs;
        c.weights[3] = s.action_weight;
        c.weights[4] = s.action_weight;
        c.critic_features = s.critic_features;
        c.critic_buffer = s.critic_buffer;
        match s.critic_solve {
            CriticSolve::Ridge(l) => {
                c.critic_ridge = l;
                c.critic_bounds = None;
            }
            CriticSolve::Bounded => c.critic_bounds = Some(vec![0.0, 1000.0]),
        }
        c.pretrained_backends = Vec::new();
        c.probe_every = usize::MAX;
        c.replay = None;
        c.sources = Default::default();
        c
    }
}

/// A mean with its 95 % bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    /// Sample size.
    pub n: usize,
    /// Mean.
    #[serde(with = "crate::nonfinite")]
    pub mean: f64,
    /// 2.5 % percentile of the bootstrap means.
    #[serde(with = "crate::nonfinite")]
    pub lo: f64,
    /// 97.5 % percentile.
    #[serde(with = "crate::nonfinite")]
    pub hi: f64,
}

/// The 95 % percentile-bootstrap interval of the mean of `v` (`b` resamples, seeded).
pub fn bootstrap_mean(v: &[f64], b: usize, seed: u64) -> MeanCi {
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n.max(1) as f64;
    if n == 0 {
        return MeanCi {
            n,
            mean: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..b)
        .map(|_| (0..n).map(|_| v[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let q = |p: f64| means[((p * (b - 1) as f64).round() as usize).min(b - 1)];
    MeanCi {
        n,
        mean,
        lo: q(0.025),
        hi: q(0.975),
    }
}

/// Whether an ordering (a difference < 0) holds, fails, or is undecided at 95 %.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// The whole interval of the difference lies below 0.
    Holds,
    /// The whole interval lies above 0.
    Fails,
    /// The interval contains 0.
    Undecided,
}

impl Verdict {
    fn of(d: &MeanCi) -> Self {
        if d.hi < 0.0 {
            Verdict::Holds
        } else if d.lo > 0.0 {
            Verdict::Fails
        } else {
            Verdict::Undecided
        }
    }

    /// The word of reports.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Fails => "fails",
            Verdict::Undecided => "undecided",
        }
    }
}

/// The result of one setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettingResult {
    /// Its id (its folder under the study's output).
    pub id: String,
    /// What differs from the base.
    pub change: String,
    /// The setting.
    pub setting: Setting,
    /// N of the actor.
    pub horizon_steps: usize,
    /// Mean accumulated cost of MPC, RQL, SQL.
    pub mpc: MeanCi,
    /// RQL.
    pub rql: MeanCi,
    /// SQL.
    pub sql: MeanCi,
    /// Paired RQL − MPC over matched (start, seed).
    pub rql_minus_mpc: MeanCi,
    /// Paired SQL − RQL.
    pub sql_minus_rql: MeanCi,
    /// RQL ≤ MPC.
    pub rql_le_mpc: Verdict,
    /// SQL ≤ RQL.
    pub sql_le_rql: Verdict,
    /// Solves the harness verified ÷ solves, over the setting's episodes.
    pub success_rate: f64,
}

/// The study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// The study file as read.
    pub config: StudyConfig,
    /// Machine and build.
    pub environment: crate::environment::Environment,
    /// The inputs' digests.
    pub provenance: crate::environment::Provenance,
    /// Per setting, the base first.
    pub settings: Vec<SettingResult>,
    /// Wall time of the run [s] (episodes reused from an earlier run take none).
    pub wall_s: f64,
}

/// Options of a study run.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Parallel episodes.
    pub jobs: usize,
    /// No progress bars.
    pub quiet: bool,
    /// Shard `i` of `n` (0-based): episodes only, no aggregation.
    pub shard: Option<(usize, usize)>,
    /// Where the study file came from, and its digest.
    pub origin: String,
    /// Its digest.
    pub digest: crate::environment::FileDigest,
}

/// Runs (or resumes) every setting; `None` for a shard (its episodes are written, nothing else).
pub fn run(c: &StudyConfig, opts: &StudyOptions) -> Result<Option<Study>, HarnessError> {
    let t0 = std::time::Instant::now();
    let (base, base_origin, base_digest) = if c.base == "paper" {
        ExperimentConfig::source(None)?
    } else {
        ExperimentConfig::source(Some(Path::new(&c.base)))?
    };
    let mut results = Vec::new();
    c.check_size(&opts.origin)?;
    let settings = c.settings();
    let base_setting = c.base_setting();
    // every setting's experiment is checked (plan size, kept steps, pred_step against dt) first
    let origin_of =
        |s: &Setting| format!("{} (setting {}, base {base_origin})", opts.origin, s.id());
    let exps: Vec<ExperimentConfig> = settings
        .iter()
        .map(|s| {
            let e = c.experiment(&base, s);
            e.check(&origin_of(s)).map(|()| e)
        })
        .collect::<Result<_, _>>()?;
    for (k, (s, exp)) in settings.iter().zip(exps).enumerate() {
        if !opts.quiet {
            eprintln!(
                "study: setting {}/{} {} ({})",
                k + 1,
                settings.len(),
                s.id(),
                s.change_from(&base_setting)
            );
        }
        let data = crate::experiment::run(
            &exp,
            &RunOptions {
                out: opts.out.join(s.id()),
                jobs: opts.jobs,
                quiet: true,
                origin: origin_of(s),
                shard: opts.shard,
                experiment_digest: Some(base_digest.clone()),
                reuse_only: false,
            },
        )?;
        if opts.shard.is_some() {
            continue;
        }
        results.push(summarise(c, s, &base_setting, &data, k as u64));
    }
    if opts.shard.is_some() {
        return Ok(None);
    }
    Ok(Some(Study {
        config: c.clone(),
        environment: crate::environment::environment(opts.jobs),
        provenance: crate::environment::Provenance {
            experiment: Some(opts.digest.clone()),
            datasets: Vec::new(),
            problems: vec![base_digest],
        },
        settings: results,
        wall_s: t0.elapsed().as_secs_f64(),
    }))
}

fn summarise(
    c: &StudyConfig,
    s: &Setting,
    base: &Setting,
    data: &crate::experiment::RunData,
    k: u64,
) -> SettingResult {
    // accumulated cost by controller and (start, seed)
    let mut cost: BTreeMap<Controller, BTreeMap<(usize, u64), f64>> = BTreeMap::new();
    let mut solves = crate::runner::SolveCounts::default();
    let mut n_steps = 0;
    for e in data.episodes.iter().filter(|e| e.in_groups()) {
        let cfg = &e.result.config;
        cost.entry(cfg.controller)
            .or_default()
            .insert((e.start, cfg.seed), e.result.accumulated_cost);
        solves.merge(&e.result.solves);
        n_steps = cfg.horizon_steps;
    }
    let of = |ctl: Controller| cost.get(&ctl).cloned().unwrap_or_default();
    let (m, r, q) = (
        of(Controller::Mpc),
        of(Controller::Rql),
        of(Controller::Sql),
    );
    let seed = c.bootstrap_seed.wrapping_add(1000 * k);
    let vals = |x: &BTreeMap<(usize, u64), f64>| x.values().copied().collect::<Vec<f64>>();
    let paired = |a: &BTreeMap<(usize, u64), f64>, b: &BTreeMap<(usize, u64), f64>| {
        a.iter()
            .filter_map(|(key, va)| b.get(key).map(|vb| va - vb))
            .collect::<Vec<f64>>()
    };
    let rql_minus_mpc = bootstrap_mean(&paired(&r, &m), c.bootstrap, seed + 3);
    let sql_minus_rql = bootstrap_mean(&paired(&q, &r), c.bootstrap, seed + 4);
    SettingResult {
        id: s.id(),
        change: s.change_from(base),
        setting: *s,
        horizon_steps: n_steps,
        mpc: bootstrap_mean(&vals(&m), c.bootstrap, seed),
        rql: bootstrap_mean(&vals(&r), c.bootstrap, seed + 1),
        sql: bootstrap_mean(&vals(&q), c.bootstrap, seed + 2),
        rql_le_mpc: Verdict::of(&rql_minus_mpc),
        sql_le_rql: Verdict::of(&sql_minus_rql),
        rql_minus_mpc,
        sql_minus_rql,
        success_rate: solves.success_rate,
    }
}

/// The study's Markdown table.
pub fn markdown(st: &Study) -> String {
    let mut s = String::new();
    let c = &st.config;
    let _ = writeln!(
        s,
        "## Sensitivity of the paper's claim ({} design, {} settings, backend {}, {} runs per start; 95 % percentile bootstrap, {} resamples)\n",
        match c.design {
            Design::OneAtATime => "one-at-a-time",
            Design::Full => "full",
        },
        st.settings.len(),
        c.backend,
        c.runs,
        c.bootstrap
    );
    let _ = writeln!(
        s,
        "Mean accumulated cost [95 % CI] per controller; paired differences over episodes matched by (start, seed); a verdict *holds* when the difference's interval lies below 0, *fails* above 0, *undecided* when it contains 0.\n"
    );
    let _ = writeln!(
        s,
        "| setting | N | MPC | RQL | SQL | RQL − MPC | RQL ≤ MPC | SQL − RQL | SQL ≤ RQL | verified |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let ci = |m: &MeanCi| format!("{:.1} [{:.1}, {:.1}]", m.mean, m.lo, m.hi);
    for r in &st.settings {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} % |",
            r.change,
            r.horizon_steps,
            ci(&r.mpc),
            ci(&r.rql),
            ci(&r.sql),
            ci(&r.rql_minus_mpc),
            r.rql_le_mpc.word(),
            ci(&r.sql_minus_rql),
            r.sql_le_rql.word(),
            100.0 * r.success_rate
        );
    }
    let count = |f: &dyn Fn(&SettingResult) -> bool| st.settings.iter().filter(|r| f(r)).count();
    let _ = writeln!(
        s,
        "\nThe paper's ordering SQL ≤ RQL ≤ MPC holds (both differences below 0) in {} of {} settings, fails (a difference above 0) in {}, and is otherwise undecided. RQL ≤ MPC: {} hold, {} fail; SQL ≤ RQL: {} hold, {} fail. Wall time {:.0} s.",
        count(&|r| r.rql_le_mpc == Verdict::Holds && r.sql_le_rql == Verdict::Holds),
        st.settings.len(),
        count(&|r| r.rql_le_mpc == Verdict::Fails || r.sql_le_rql == Verdict::Fails),
        count(&|r| r.rql_le_mpc == Verdict::Holds),
        count(&|r| r.rql_le_mpc == Verdict::Fails),
        count(&|r| r.sql_le_rql == Verdict::Holds),
        count(&|r| r.sql_le_rql == Verdict::Fails),
        st.wall_s
    );
    s
}

/// The forest plot of the paired differences: one row per setting, RQL − MPC on the left and
/// SQL − RQL on the right, each a mean with its 95 % interval, a line at 0.
pub fn forest(st: &Study, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    let n = st.settings.len();
    let h = (80 + 28 * n) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (left, right) = root.split_horizontally(500);
        for (panel, (area, title, pick)) in [
            (
                left,
                "RQL − MPC (< 0: RQL better)",
                (|r: &SettingResult| r.rql_minus_mpc) as fn(&SettingResult) -> MeanCi,
            ),
            (
                right,
                "SQL − RQL (< 0: SQL better)",
                |r: &SettingResult| r.sql_minus_rql,
            ),
        ]
        .into_iter()
        .enumerate()
        {
            let ds: Vec<MeanCi> = st.settings.iter().map(pick).collect();
            let (mut lo, mut hi) = ds
                .iter()
                .filter(|d| d.lo.is_finite() && d.hi.is_finite())
                .fold((0.0f64, 0.0f64), |(a, b), d| (a.min(d.lo), b.max(d.hi)));
            let pad = 0.05 * (hi - lo).max(1.0);
            lo -= pad;
            hi += pad;
            let mut chart = ChartBuilder::on(&area)
                .caption(title, ("sans-serif", 14))
                .margin(8)
                .x_label_area_size(30)
                // the settings are named once, on the left panel
                .y_label_area_size(if panel == 0 { 190 } else { 10 })
                .build_cartesian_2d(crate::figures::lin_axis(lo, hi), -0.5..(n as f64 - 0.5))
                .map_err(|e| e.to_string())?;
            let labels: Vec<String> = st.settings.iter().map(|r| r.change.clone()).collect();
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(n.max(1))
                .y_label_formatter(&|y| {
                    let i = y.round();
                    if panel == 0 && (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len()
                    {
                        labels[n - 1 - i as usize].clone()
                    } else {
                        String::new()
                    }
                })
                .x_desc("accumulated cost difference")
                .draw()
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(LineSeries::new(
                    vec![(0.0, -0.5), (0.0, n as f64 - 0.5)],
                    BLACK.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
            for (i, d) in ds.iter().enumerate() {
                let y = (n - 1 - i) as f64;
                let colour = match Verdict::of(d) {
                    Verdict::Holds => RGBColor(44, 160, 44),
                    Verdict::Fails => RGBColor(214, 39, 40),
                    Verdict::Undecided => RGBColor(120, 120, 120),
                };
                if d.lo.is_finite() && d.hi.is_finite() {
                    chart
                        .draw_series(LineSeries::new(
                            vec![(d.lo, y), (d.hi, y)],
                            colour.stroke_width(2),
                        ))
                        .map_err(|e| e.to_string())?;
                    chart
                        .draw_series(std::iter::once(Circle::new(
                            (d.mean, y),
                            4,
                            colour.filled(),
                        )))
                        .map_err(|e| e.to_string())?;
                }
            }
        }
        root.present().map_err(|e| e.to_string())?;
    }
    crate::io::write_atomic(path, svg.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))
}

/// Writes `out/study.json`, `out/study.md`, `out/forest.svg` and `out/report.html`; returns
/// the Markdown.
pub fn write(st: &Study, out: &Path) -> std::io::Result<String> {
    let md = markdown(st);
    let json = serde_json::to_string_pretty(st).map_err(std::io::Error::other)?;
    crate::io::write_atomic(&out.join("study.json"), json.as_bytes())?;
    crate::io::write_atomic(&out.join("study.md"), md.as_bytes())?;
    let fig = out.join("forest.svg");
    forest(st, &fig).map_err(std::io::Error::other)?;
    let note = crate::report::timing_note(st.environment.jobs);
    crate::report::html::write(
        out,
        &crate::report::html::Page {
            title: "mpcrl study: the paper's claim across the settings it leaves open".into(),
            markdown: &md,
            figures: vec![fig],
            environment: &st.environment,
            provenance: &st.provenance,
            timing_note: &note,
        },
    )?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bootstrap_interval_covers_the_mean_and_shrinks_with_n() {
        // a sample of known mean 10 and sd 2 (±2 alternating)
        let small: Vec<f64> = (0..10)
            .map(|i| if i % 2 == 0 { 8.0 } else { 12.0 })
            .collect();
        let big: Vec<f64> = (0..1000)
            .map(|i| if i % 2 == 0 { 8.0 } else { 12.0 })
            .collect();
        let a = bootstrap_mean(&small, 5000, 1);
        let b = bootstrap_mean(&big, 5000, 1);
        assert_eq!(a.mean, 10.0);
        assert!(a.lo < 10.0 && 10.0 < a.hi, "{a:?}");
        // the normal interval of the mean: ±1.96·2/√n
        let want = 1.96 * 2.0 / (10f64).sqrt();
        assert!(
            ((a.hi - a.lo) / 2.0 - want).abs() < 0.35 * want,
            "{a:?} vs ±{want}"
        );
        let want_big = 1.96 * 2.0 / (1000f64).sqrt();
        assert!(
            ((b.hi - b.lo) / 2.0 - want_big).abs() < 0.15 * want_big,
            "{b:?}"
        );
        assert!(Verdict::of(&bootstrap_mean(&[-3.0, -2.0, -4.0, -2.5], 1000, 2)) == Verdict::Holds);
        assert!(Verdict::of(&bootstrap_mean(&[3.0, 2.0, 4.0, 2.5], 1000, 2)) == Verdict::Fails);
        assert!(
            Verdict::of(&bootstrap_mean(&[-3.0, 2.0, -4.0, 2.5], 1000, 2)) == Verdict::Undecided
        );
    }
}
