//! `mpcrl bench`: the latency targets, measured in one run.
//!
//! - cost+gradient of the actor per controller at N = 12 (median of batches);
//! - per-step latency of every backend warm-started in closed loop: the states of the embedded
//!   dataset replayed (identical states for every backend), MPC at N = 12, with the share of
//!   steps whose objective is within 1e-6 relative of the best backend's;
//! - one TD critic update (M = 10, 15 features);
//! - cold solves from zero of the oracle cases (../shared/oracle/cases.json), per case and backend;
//! - growth with the horizon: N = 2 … 48, the replay's median latency and cost+gradient time,
//!   with the exponent of a least-squares fit latency ∝ N^p.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use mpcrl_solvers::{make_backend, BackendKind, BackendSettings, Nlp};
use serde::{Deserialize, Serialize};

use crate::actor::{ActorProblem, ActorSpec, Controller};
use crate::cost::{Critic, Features};
use crate::critic::{TdCritic, TdSettings};
use crate::model::Profile;
use crate::problem::{parse_json, InputError, ProblemFile, RawProblem};
use crate::replay::{self, Goal, ReplayConfig};
use crate::stats::median;

/// A measured figure against its target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// What.
    pub what: String,
    /// Target [s] (None: no target, reported for comparison).
    pub target_s: Option<f64>,
    /// Measured median [s].
    pub measured_s: f64,
    /// Whether the target is met.
    pub met: Option<bool>,
    /// Share of solves within 1e-6 relative of the best objective (solver rows).
    pub within_1e6: Option<f64>,
    /// The backend of a solver row.
    #[serde(default)]
    pub backend: Option<String>,
}

/// Cold solves of one oracle case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseTiming {
    /// Case index in cases.json.
    pub case: usize,
    /// Controller.
    pub controller: Controller,
    /// N.
    pub horizon_steps: usize,
    /// IPOPT's wall median from cases.json (for orientation; the peer script measures it anew).
    pub ipopt_file_median_s: f64,
    /// Median cold solve time per backend [s].
    pub median_s: BTreeMap<String, f64>,
    /// Relative objective error to the oracle per backend.
    pub rel_error: BTreeMap<String, f64>,
}

/// One horizon of the scaling sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalingPoint {
    /// N.
    pub n: usize,
    /// cost+gradient median [s].
    pub cost_gradient_s: f64,
    /// Median warm-started per-step latency per backend [s].
    pub latency_s: BTreeMap<String, f64>,
}

/// The benchmark result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bench {
    /// Environment.
    pub environment: crate::report::Environment,
    /// The targets.
    pub targets: Vec<Target>,
    /// Cold solves of the oracle cases (empty without ../shared).
    pub cases: Vec<CaseTiming>,
    /// Scaling sweep.
    pub scaling: Vec<ScalingPoint>,
    /// Fitted exponent p of latency ∝ N^p per backend, and for cost+gradient.
    pub exponents: BTreeMap<String, f64>,
}

/// The actor problem every benchmark uses (paper limits, rcognita's weights, the oracle's critic
/// weights for RQL/SQL), at N actions.
pub fn spec(controller: Controller, n: usize) -> ActorSpec {
    ActorSpec {
        controller,
        horizon_steps: n,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        limits: Profile::Paper.limits(),
        critic: controller.uses_critic().then(|| Critic {
            features: Features::Quadratic,
            theta: vec![
                2.0, 0.0, 0.0, 1.6, 0.0, 12.0, 2.4, -0.6, 0.0, 1.5, 0.0, 0.2, 0.5, 0.0, 0.05,
            ],
        }),
    }
}

/// The TD critic every benchmark updates: M = 10, 15 features, a full buffer of a plausible start.
pub fn filled_critic() -> TdCritic {
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let settings = TdSettings {
        features: Features::Quadratic,
        buffer: 10,
        gamma: 1.0,
        ridge: 100.0,
        max_weight: 1e6,
    };
    let mut critic = TdCritic::new(settings, w, Features::Quadratic.weights_of_running_cost(&w));
    for k in 0..10 {
        let s = k as f64 * 0.1;
        critic.push([
            -2.0 + 0.02 * s,
            -2.0 + 0.01 * s,
            0.1 * s,
            0.22,
            1.0 - 0.1 * s,
        ]);
    }
    critic
}

/// Median per-call time of `f` over `batches` batches of `reps` calls.
fn time_per_call(batches: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t = Vec::with_capacity(batches);
    for _ in 0..batches {
        let t0 = Instant::now();
        for _ in 0..reps {
            f();
        }
        t.push(t0.elapsed().as_secs_f64() / reps as f64);
    }
    median(&t)
}

fn cost_gradient_time(controller: Controller, n: usize) -> f64 {
    let p = ActorProblem::new(spec(controller, n), [-2.0, -2.0, 0.0]);
    let u: Vec<f64> = (0..p.dim())
        .map(|i| 0.1 * ((i as f64) * 0.7).sin())
        .collect();
    let mut g = vec![0.0; p.dim()];
    time_per_call(51, 2000, || {
        black_box(p.cost_gradient(black_box(&u), &mut g));
    })
}

fn replay_latency(
    backends: &[BackendKind],
    n: usize,
    max_steps: Option<usize>,
) -> Result<replay::ReplayResult, InputError> {
    let cfg = ReplayConfig {
        controller: Controller::Mpc,
        backends: backends.to_vec(),
        horizon_steps: n,
        dt: 0.1,
        pred_step: 0.1,
        weights: [1.0, 10.0, 1.0, 0.0, 0.0],
        gamma: 1.0,
        profile: Profile::Paper,
        goal: Goal::Pose([0.0; 3]),
        critic: None,
        prepare: Default::default(),
        max_steps,
        settings: Vec::new(),
    };
    replay::run(Path::new(crate::dataset::EMBEDDED_NAME), &cfg)
}

/// The targets of issue 5, per backend.
fn target_of(kind: BackendKind) -> Option<f64> {
    match kind {
        BackendKind::Sqp => Some(500e-6),
        BackendKind::Lbfgs => Some(150e-6),
        _ => None,
    }
}

/// Runs the benchmark. `cases` is the oracle file when present.
pub fn run(cases: Option<&Path>, repeat: usize, scaling_ns: &[usize]) -> Result<Bench, InputError> {
    let backends = [
        BackendKind::Sqp,
        BackendKind::SqpRti,
        BackendKind::Lbfgs,
        BackendKind::Panoc,
        BackendKind::NelderMead,
    ];
    let mut targets = Vec::new();
    for c in Controller::ALL {
        let t = cost_gradient_time(c, 12);
        targets.push(Target {
            what: format!("cost+gradient, {c}, N = 12"),
            target_s: Some(1e-6),
            measured_s: t,
            met: Some(t <= 1e-6),
            within_1e6: None,
            backend: None,
        });
    }
    {
        let p = ActorProblem::new(spec(Controller::Mpc, 12), [-2.0, -2.0, 0.0]);
        let u: Vec<f64> = (0..p.dim())
            .map(|i| 0.1 * ((i as f64) * 0.7).sin())
            .collect();
        let mut h = vec![0.0; p.dim() * p.dim()];
        let t = time_per_call(31, 200, || {
            black_box(p.hessian(black_box(&u), &mut h));
        });
        targets.push(Target {
            what: "exact Hessian (dual numbers over the adjoint), MPC, N = 12".into(),
            target_s: None,
            measured_s: t,
            met: None,
            within_1e6: None,
            backend: None,
        });
        let mut rti = make_backend(&BackendSettings::default_for(BackendKind::SqpRti))
            .expect("defaults are valid");
        let mut x = vec![0.0; p.dim()];
        let t = time_per_call(31, 50, || {
            black_box(rti.solve(&p, &u, &mut x).ok());
        });
        targets.push(Target {
            what: "one SQP iteration (Hessian, regularisation, Clarabel QP, line search), N = 12"
                .into(),
            target_s: None,
            measured_s: t,
            met: None,
            within_1e6: None,
            backend: None,
        });
    }
    let res = replay_latency(&backends, 12, None)?;
    for k in backends {
        let s = &res.summary[k.name()];
        let within = res
            .steps
            .iter()
            .filter(|st| st.backends[k.name()].gap <= 1e-6)
            .count() as f64
            / res.steps.len() as f64;
        let t = target_of(k);
        targets.push(Target {
            what: format!(
                "{} per step, MPC N = 12, warm-started, {} replayed states",
                k.name(),
                res.steps.len()
            ),
            target_s: t,
            measured_s: s.latency_s.median,
            met: t.map(|t| s.latency_s.median <= t),
            within_1e6: Some(within),
            backend: Some(k.name().to_string()),
        });
    }
    // critic update, M = 10
    let mut critic = filled_critic();
    let t = time_per_call(51, 200, || {
        black_box(critic.update());
    });
    targets.push(Target {
        what: "critic update, M = 10, 15 features".into(),
        target_s: Some(20e-6),
        measured_s: t,
        met: Some(t <= 20e-6),
        within_1e6: None,
        backend: None,
    });

    let mut case_rows = Vec::new();
    if let Some(path) = cases {
        #[derive(Deserialize)]
        struct Case {
            problem: RawProblem,
            best_objective: f64,
            ipopt_wall_median_s: f64,
        }
        #[derive(Deserialize)]
        struct Cases {
            cases: Vec<Case>,
        }
        let text = std::fs::read_to_string(path).map_err(|source| InputError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let all: Cases = parse_json(&path.display().to_string(), &text)?;
        let kinds = [BackendKind::Sqp, BackendKind::Lbfgs, BackendKind::Panoc];
        let mut solvers: Vec<_> = kinds
            .iter()
            .map(|&k| {
                (
                    k,
                    make_backend(&BackendSettings::default_for(k)).expect("defaults are valid"),
                )
            })
            .collect();
        for (i, c) in all.cases.into_iter().enumerate() {
            let file = ProblemFile::validate(&format!("case {i}"), c.problem)?;
            let p = file.problem();
            let x0 = vec![0.0; p.dim()];
            let mut x = vec![0.0; p.dim()];
            let (mut med, mut err) = (BTreeMap::new(), BTreeMap::new());
            for (k, b) in solvers.iter_mut() {
                let mut times = Vec::with_capacity(repeat);
                let mut obj = f64::NAN;
                for _ in 0..repeat {
                    let t0 = Instant::now();
                    let st = b
                        .solve(&p, &x0, &mut x)
                        .map_err(|e| InputError::field("bench", "backend", e.to_string()))?;
                    times.push(t0.elapsed().as_secs_f64());
                    obj = st.objective;
                }
                med.insert(k.name().to_string(), median(&times));
                err.insert(
                    k.name().to_string(),
                    (obj - c.best_objective) / c.best_objective.abs().max(1.0),
                );
            }
            case_rows.push(CaseTiming {
                case: i,
                controller: file.spec.controller,
                horizon_steps: file.spec.horizon_steps,
                ipopt_file_median_s: c.ipopt_wall_median_s,
                median_s: med,
                rel_error: err,
            });
        }
    }

    let scaled = [
        BackendKind::Sqp,
        BackendKind::SqpRti,
        BackendKind::Lbfgs,
        BackendKind::Panoc,
    ];
    let mut scaling = Vec::new();
    for &n in scaling_ns {
        let r = replay_latency(&scaled, n, Some(100))?;
        scaling.push(ScalingPoint {
            n,
            cost_gradient_s: cost_gradient_time(Controller::Mpc, n),
            latency_s: scaled
                .iter()
                .map(|k| (k.name().to_string(), r.summary[k.name()].latency_s.median))
                .collect(),
        });
    }
    let fit = |ys: Vec<f64>| -> f64 {
        let pts: Vec<(f64, f64)> = scaling
            .iter()
            .zip(ys)
            .map(|(s, y)| ((s.n as f64).ln(), y.ln()))
            .collect();
        let m = pts.len() as f64;
        let (sx, sy) = (
            pts.iter().map(|p| p.0).sum::<f64>() / m,
            pts.iter().map(|p| p.1).sum::<f64>() / m,
        );
        let num: f64 = pts.iter().map(|p| (p.0 - sx) * (p.1 - sy)).sum();
        let den: f64 = pts.iter().map(|p| (p.0 - sx).powi(2)).sum();
        num / den
    };
    let mut exponents = BTreeMap::new();
    if scaling.len() >= 2 {
        exponents.insert(
            "cost+gradient".to_string(),
            fit(scaling.iter().map(|s| s.cost_gradient_s).collect()),
        );
        for k in scaled {
            exponents.insert(
                k.name().to_string(),
                fit(scaling.iter().map(|s| s.latency_s[k.name()]).collect()),
            );
        }
    }
    Ok(Bench {
        environment: crate::report::environment(1),
        targets,
        cases: case_rows,
        scaling,
        exponents,
    })
}

fn fmt_t(t: f64) -> String {
    if t < 1e-6 {
        format!("{:.0} ns", t * 1e9)
    } else if t < 1e-3 {
        format!("{:.1} µs", t * 1e6)
    } else {
        format!("{:.2} ms", t * 1e3)
    }
}

/// Markdown tables of a benchmark; `ipopt` holds IPOPT's measured median per case when the peer
/// script supplies it.
pub fn markdown(b: &Bench, ipopt: Option<&BTreeMap<usize, f64>>) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let e = &b.environment;
    let _ = writeln!(
        s,
        "mpcrl {} ({}), {} × {} cores, {}\n",
        e.mpcrl_version,
        &e.git_commit[..e.git_commit.len().min(10)],
        e.cpu_model,
        e.cores,
        e.created
    );
    let _ = writeln!(
        s,
        "| what | target | measured (median) | met | objective within 1e-6 of the best | PANOC / this |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let panoc = b
        .targets
        .iter()
        .find(|t| t.backend.as_deref() == Some("panoc"))
        .map(|t| t.measured_s);
    for t in &b.targets {
        let ratio = match (t.backend.as_ref(), panoc) {
            (Some(_), Some(p)) => format!("{:.2}×", p / t.measured_s),
            _ => "–".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            t.what,
            t.target_s.map_or("–".into(), |x| format!("≤ {}", fmt_t(x))),
            fmt_t(t.measured_s),
            t.met.map_or("–", |m| if m { "yes" } else { "no" }),
            t.within_1e6
                .map_or("–".into(), |w| format!("{:.1} %", 100.0 * w)),
            ratio
        );
    }
    if let (false, Some(ip)) = (b.cases.is_empty(), ipopt) {
        let _ = writeln!(s, "\nCold solves from zero of the oracle cases, medians over the cases of each horizon (ratios per case, then the median; IPOPT measured in the same run):\n");
        let _ = writeln!(s, "| backend | N | cases | median solve | IPOPT / this | PANOC / this | target vs IPOPT | met |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        let mut ns: Vec<usize> = b.cases.iter().map(|c| c.horizon_steps).collect();
        ns.sort_unstable();
        ns.dedup();
        for name in b.cases[0].median_s.keys() {
            for &n in &ns {
                let cs: Vec<&CaseTiming> = b
                    .cases
                    .iter()
                    .filter(|c| c.horizon_steps == n && ip.contains_key(&c.case))
                    .collect();
                if cs.is_empty() {
                    continue;
                }
                let t: Vec<f64> = cs.iter().map(|c| c.median_s[name]).collect();
                let r_ip: Vec<f64> = cs.iter().map(|c| ip[&c.case] / c.median_s[name]).collect();
                let r_pa: Vec<f64> = cs
                    .iter()
                    .filter_map(|c| c.median_s.get("panoc").map(|p| p / c.median_s[name]))
                    .collect();
                let target = match name.as_str() {
                    "sqp" => Some(5.0),
                    "lbfgs" => Some(10.0),
                    _ => None,
                };
                let m = median(&r_ip);
                let _ = writeln!(
                    s,
                    "| {name} | {n} | {} | {} | {:.1}× | {:.2}× | {} | {} |",
                    cs.len(),
                    fmt_t(median(&t)),
                    m,
                    median(&r_pa),
                    target.map_or("–".into(), |x| format!("≥ {x}×")),
                    target.map_or("–", |x| if m >= x { "yes" } else { "no" })
                );
            }
        }
    }
    if !b.cases.is_empty() {
        let _ = writeln!(
            s,
            "\nCold solves from zero of the {} oracle cases (median per case):\n",
            b.cases.len()
        );
        let names: Vec<&String> = b.cases[0].median_s.keys().collect();
        let mut ratio: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        for c in &b.cases {
            let ip = ipopt.and_then(|m| m.get(&c.case)).copied();
            for n in &names {
                if let Some(ip) = ip {
                    ratio.entry("ipopt").or_default();
                    ratio
                        .entry(n.as_str())
                        .or_default()
                        .push(ip / c.median_s[*n]);
                }
            }
        }
        let _ = write!(s, "| case | controller | N |");
        for n in &names {
            let _ = write!(s, " {n} |");
        }
        if ipopt.is_some() {
            let _ = write!(s, " IPOPT (measured) |");
            for n in &names {
                let _ = write!(s, " IPOPT / {n} |");
            }
        }
        let _ = writeln!(s);
        let cols = 3 + names.len() + if ipopt.is_some() { 1 + names.len() } else { 0 };
        let _ = writeln!(s, "|{}", "---|".repeat(cols));
        for c in &b.cases {
            let _ = write!(s, "| {} | {} | {} |", c.case, c.controller, c.horizon_steps);
            for n in &names {
                let _ = write!(s, " {} |", fmt_t(c.median_s[*n]));
            }
            if let Some(m) = ipopt {
                let ip = m.get(&c.case).copied().unwrap_or(f64::NAN);
                let _ = write!(s, " {} |", fmt_t(ip));
                for n in &names {
                    let _ = write!(s, " {:.1}× |", ip / c.median_s[*n]);
                }
            }
            let _ = writeln!(s);
        }
        if ipopt.is_some() {
            let _ = writeln!(s);
            for n in &names {
                if let Some(r) = ratio.get(n.as_str()) {
                    let min = r.iter().copied().fold(f64::INFINITY, f64::min);
                    let _ = writeln!(
                        s,
                        "- IPOPT / {n}: median {:.1}×, smallest {:.1}× over the cases",
                        median(r),
                        min
                    );
                }
            }
        }
    }
    if !b.scaling.is_empty() {
        let _ = writeln!(
            s,
            "\nGrowth with the horizon (MPC, 100 replayed states, median per step):\n"
        );
        let names: Vec<&String> = b.scaling[0].latency_s.keys().collect();
        let _ = write!(s, "| N | cost+gradient |");
        for n in &names {
            let _ = write!(s, " {n} |");
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "|{}", "---|".repeat(2 + names.len()));
        for p in &b.scaling {
            let _ = write!(s, "| {} | {} |", p.n, fmt_t(p.cost_gradient_s));
            for n in &names {
                let _ = write!(s, " {} |", fmt_t(p.latency_s[*n]));
            }
            let _ = writeln!(s);
        }
        let ex: Vec<String> = b
            .exponents
            .iter()
            .map(|(k, v)| format!("{k} N^{v:.2}"))
            .collect();
        let _ = writeln!(
            s,
            "\nFitted growth (least squares on log–log): {}",
            ex.join(", ")
        );
    }
    s
}

/// The scaling figure (latency against N per backend, log–log).
pub fn scaling_figure(b: &Bench, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let nmax = b.scaling.iter().map(|p| p.n).max().unwrap_or(2) as f64;
        let all: Vec<f64> = b
            .scaling
            .iter()
            .flat_map(|p| {
                p.latency_s
                    .values()
                    .copied()
                    .chain(std::iter::once(p.cost_gradient_s))
            })
            .collect();
        let (lo, hi) = (
            all.iter().copied().fold(f64::INFINITY, f64::min) / 2.0,
            all.iter().copied().fold(0.0, f64::max) * 2.0,
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Median per-step latency against N (MPC, replayed states)",
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d((1.5..nmax * 1.2).log_scale(), (lo..hi).log_scale())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("N (actions)")
            .y_desc("seconds")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(|e| e.to_string())?;
        let colors = [
            RGBColor(31, 119, 180),
            RGBColor(214, 39, 40),
            RGBColor(44, 160, 44),
            RGBColor(148, 103, 189),
            RGBColor(255, 127, 14),
        ];
        let mut names: Vec<String> = b
            .scaling
            .first()
            .map(|p| p.latency_s.keys().cloned().collect())
            .unwrap_or_default();
        names.push("cost+gradient".into());
        for (i, name) in names.iter().enumerate() {
            let c = colors[i % colors.len()];
            let pts: Vec<(f64, f64)> = b
                .scaling
                .iter()
                .map(|p| {
                    (
                        p.n as f64,
                        if name == "cost+gradient" {
                            p.cost_gradient_s
                        } else {
                            p.latency_s[name]
                        },
                    )
                })
                .collect();
            let label = format!(
                "{name} (N^{:.2})",
                b.exponents.get(name).copied().unwrap_or(f64::NAN)
            );
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    crate::report::write_atomic(path, svg.as_bytes()).map_err(|e| e.to_string())
}

/// The oracle cases of the shared folder (`../shared/oracle/cases.json` beside the crate), when
/// present.
pub fn default_cases() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/oracle/cases.json");
    p.exists().then_some(p)
}

/// Reads IPOPT's measured medians per case: a JSON object `{"case index": seconds}` (from
/// `benches/peers`); keys that are not case indices are left out.
pub fn read_ipopt(path: &Path) -> Result<BTreeMap<usize, f64>, InputError> {
    let m: BTreeMap<String, f64> = crate::problem::read_json(path)?;
    Ok(m.into_iter()
        .filter_map(|(k, v)| k.parse().ok().map(|k| (k, v)))
        .collect())
}
