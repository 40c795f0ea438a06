//! The fine prediction steps: the 1.2 s horizon at N = 12 … 120 (h = 1.2/N), cold
//! solves of the fine-step oracle (`benches/peers/fine_cases.py`: IPOPT's optima and its cold
//! times measured in the same run) and closed-loop MPC episodes at δ = h, with the growth
//! exponents per backend.

use std::collections::BTreeMap;
use std::path::Path;

use mpcrl_solvers::{BackendKind, Nlp};

use crate::actor::Controller;
use crate::error::HarnessError;
use crate::runner::{gap, SolveCounts, Stepper, StepperOptions};
use crate::stats::{median, Latency};

use super::oracle::Cases;
use super::CLOSED_LOOP_STARTS;
use crate::results::bench::{FineCase, FineLoop, FineSweep, SlowSplit};

/// The backends of the fine-step sweep: sqp, sqp-rti and lbfgs, and the peer panoc (cold only).
pub const FINE_BACKENDS: [BackendKind; 4] = [
    BackendKind::SQP,
    BackendKind::SQP_RTI,
    BackendKind::LBFGS,
    BackendKind::PANOC,
];

/// The backends of the fine-step closed loops.
pub const FINE_LOOP_BACKENDS: [BackendKind; 3] =
    [BackendKind::SQP, BackendKind::SQP_RTI, BackendKind::LBFGS];

/// Duration of each fine-step closed-loop episode [s].
pub const FINE_LOOP_DURATION_S: f64 = 20.0;

/// Least-squares slope of ln y against ln n.
pub fn fit_exponent(points: &[(usize, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(_, y)| *y > 0.0 && y.is_finite())
        .map(|&(n, y)| ((n as f64).ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return f64::NAN;
    }
    let m = pts.len() as f64;
    let sx = pts.iter().map(|p| p.0).sum::<f64>() / m;
    let sy = pts.iter().map(|p| p.1).sum::<f64>() / m;
    let num: f64 = pts.iter().map(|p| (p.0 - sx) * (p.1 - sy)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - sx).powi(2)).sum();
    num / den
}

/// Runs the sweep: `repeat` timed cold solves per case and backend (round-robin), then the
/// closed loops when `closed_loop`.
pub fn run(path: &Path, repeat: usize, closed_loop: bool) -> Result<FineSweep, HarnessError> {
    let text = crate::input::read_text(path)?;
    let all: Cases = crate::input::parse_json(&path.display().to_string(), &text)?;
    let mut cases = Vec::new();
    for (i, c) in all.cases.into_iter().enumerate() {
        let file = crate::problem::ProblemFile::validate(
            &format!("{} case {i}", path.display()),
            c.problem,
        )?;
        let state = file.problem().state();
        let x0 = vec![0.0; file.problem().dim()];
        let mut steppers = FINE_BACKENDS
            .iter()
            .map(|&k| Stepper::with_problem(file.problem(), &StepperOptions::defaults(k)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut times = vec![Vec::new(); steppers.len()];
        let mut last = Vec::new();
        for _ in 0..repeat.max(1) {
            last.clear();
            for (st, t) in steppers.iter_mut().zip(times.iter_mut()) {
                let j = st.solve_from(state, &x0);
                t.push(j.time_s);
                last.push(j);
            }
        }
        let mut row = FineCase {
            case: i,
            controller: file.spec.controller,
            horizon_steps: file.spec.horizon_steps,
            ipopt_s: c.ipopt_wall_median_s,
            median_s: BTreeMap::new(),
            rel_error: BTreeMap::new(),
            verified: BTreeMap::new(),
            iterations: BTreeMap::new(),
        };
        for ((&k, t), j) in FINE_BACKENDS.iter().zip(&times).zip(&last) {
            row.median_s.insert(k, median(t));
            row.rel_error
                .insert(k, gap(j.objective(), c.best_objective));
            row.verified.insert(k, j.verified());
            row.iterations.insert(k, j.iterations());
        }
        cases.push(row);
    }
    let ns: Vec<usize> = {
        let mut v: Vec<usize> = cases.iter().map(|c| c.horizon_steps).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let mut loops = Vec::new();
    if closed_loop {
        for &n in &ns {
            for k in FINE_LOOP_BACKENDS {
                loops.push(fine_loop(k, n)?);
            }
        }
    }
    let cold_median = |n: usize, f: &dyn Fn(&FineCase) -> Option<f64>| {
        let t: Vec<f64> = cases
            .iter()
            .filter(|c| c.horizon_steps == n)
            .filter_map(f)
            .collect();
        (n, median(&t))
    };
    let mut cold_exponents = BTreeMap::new();
    for k in FINE_BACKENDS {
        let pts: Vec<_> = ns
            .iter()
            .map(|&n| cold_median(n, &|c| c.median_s.get(&k).copied()))
            .collect();
        cold_exponents.insert(k.name().to_string(), fit_exponent(&pts));
    }
    let pts: Vec<_> = ns
        .iter()
        .map(|&n| cold_median(n, &|c| Some(c.ipopt_s)))
        .collect();
    cold_exponents.insert("ipopt".into(), fit_exponent(&pts));
    let mut warm_exponents = BTreeMap::new();
    for k in FINE_LOOP_BACKENDS {
        let pts: Vec<_> = loops
            .iter()
            .filter(|l| l.backend == k)
            .map(|l| (l.horizon_steps, l.latency.p50))
            .collect();
        if pts.len() >= 2 {
            warm_exponents.insert(k.name().to_string(), fit_exponent(&pts));
        }
    }
    Ok(FineSweep {
        about: all.about.unwrap_or_default(),
        cases,
        closed_loop: loops,
        cold_exponents,
        warm_exponents,
        peers: None,
    })
}

/// MPC episodes of `kind` from the closed-loop starts, N actions over 1.2 s, δ = h.
fn fine_loop(kind: BackendKind, n: usize) -> Result<FineLoop, HarnessError> {
    let h = 1.2 / n as f64;
    let mut costs = Vec::new();
    let mut times = Vec::new();
    let mut iterations = 0u64;
    let mut solves = SolveCounts::default();
    let mut records = Vec::new();
    for start in CLOSED_LOOP_STARTS {
        let raw = crate::episode::RawEpisode {
            controller: Some(Controller::Mpc),
            backend: Some(kind),
            horizon_steps: Some(n as f64),
            pred_step: Some(h),
            dt: Some(h),
            start: Some(start.to_vec()),
            duration: Some(FINE_LOOP_DURATION_S),
            ..Default::default()
        };
        let cfg = raw.validate("bench fine-step closed loop")?;
        let r = crate::episode::run(&cfg)?;
        costs.push(r.accumulated_cost);
        times.extend(r.records.iter().map(|s| s.solve_time_s));
        iterations += r.records.iter().map(|s| s.iterations).sum::<u64>();
        solves.merge(&r.solves);
        records.push(r.records);
    }
    let latency = Latency::of(&times);
    let iterations_mean = iterations as f64 / times.len().max(1) as f64;
    let mut slow = SlowSplit::default();
    for (i, st) in records.iter().flat_map(|r| r.iter().enumerate()) {
        if st.solve_time_s <= MAX_TAIL * latency.p50 {
            continue;
        }
        slow.total += 1;
        if i == 0 {
            slow.first += 1;
        } else if st.fallback {
            slow.fallback += 1;
        } else if st.iterations as f64 > 2.0 * iterations_mean {
            slow.iterations += 1;
        } else {
            slow.other += 1;
        }
    }
    Ok(FineLoop {
        horizon_steps: n,
        backend: kind,
        dt_s: h,
        deadline_misses: times.iter().filter(|&&t| t > h).count() as u64,
        iterations_mean,
        latency,
        costs,
        solves,
        slow,
    })
}

/// The largest growth exponent of the warm p50 from N = 12 to 120.
const MAX_WARM_EXPONENT: f64 = 1.2;
/// The largest p99 / p50 of sqp's closed loop.
const MAX_TAIL: f64 = 4.0;

/// The sweep's Markdown: cold solves per (backend, N), closed loops, exponents, targets.
pub fn markdown(f: &FineSweep) -> String {
    use super::markdown::fmt_t;
    use std::fmt::Write as _;
    let mut s = String::new();
    let ns: Vec<usize> = {
        let mut v: Vec<usize> = f.cases.iter().map(|c| c.horizon_steps).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let _ = writeln!(
        s,
        "\nFine prediction steps: the 1.2 s horizon at h = 1.2 s / N, cold solves from zero of the {} cases of the fine-step oracle (benches/peers/fine_cases.py: IPOPT's optima from 8 starts at tol 1e-10, its cold solves from zero timed in the same run):\n",
        f.cases.len()
    );
    let _ = writeln!(
        s,
        "| backend | N | cases | median cold solve | IPOPT cold (median) | IPOPT / this (median of per-case ratios) | verified | within 1e-6 of IPOPT's best | largest gap | median iterations |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for k in FINE_BACKENDS {
        for &n in &ns {
            let at: Vec<&FineCase> = f.cases.iter().filter(|c| c.horizon_steps == n).collect();
            let t: Vec<f64> = at.iter().map(|c| c.median_s[&k]).collect();
            let ip: Vec<f64> = at.iter().map(|c| c.ipopt_s).collect();
            let ratio: Vec<f64> = at.iter().map(|c| c.ipopt_s / c.median_s[&k]).collect();
            let verified = at.iter().filter(|c| c.verified[&k]).count();
            let within = at.iter().filter(|c| c.rel_error[&k] <= 1e-6).count();
            let worst = at
                .iter()
                .map(|c| c.rel_error[&k])
                .fold(f64::NEG_INFINITY, f64::max);
            let it: Vec<f64> = at.iter().map(|c| c.iterations[&k] as f64).collect();
            let _ = writeln!(
                s,
                "| {k} | {n} | {} | {} | {} | {:.1}× | {verified}/{} | {within}/{} | {worst:.1e} | {:.0} |",
                at.len(),
                fmt_t(median(&t)),
                fmt_t(median(&ip)),
                median(&ratio),
                at.len(),
                at.len(),
                median(&it)
            );
        }
    }
    if !f.closed_loop.is_empty() {
        let _ = writeln!(
            s,
            "\nClosed loop at δ = h = 1.2 s / N: MPC, {} starts, {FINE_LOOP_DURATION_S} s each, the model plant; a miss is a step whose solve took longer than δ:\n",
            CLOSED_LOOP_STARTS.len()
        );
        let _ = writeln!(
            s,
            "| backend | N | δ | p50 | p95 | p99 | max | p99 / p50 | misses | mean iterations | verified | cost (sum over starts) | slow steps (> {MAX_TAIL}× p50): first / fallback / > 2× mean iterations / other |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for l in &f.closed_loop {
            let _ = writeln!(
                s,
                "| {} | {} | {:.3} s | {} | {} | {} | {} | {:.1} | {}/{} | {:.2} | {} | {:.3} | {}: {} / {} / {} / {} |",
                l.backend,
                l.horizon_steps,
                l.dt_s,
                fmt_t(l.latency.p50),
                fmt_t(l.latency.p95),
                fmt_t(l.latency.p99),
                fmt_t(l.latency.max),
                l.latency.p99 / l.latency.p50,
                l.deadline_misses,
                l.latency.n,
                l.iterations_mean,
                crate::report::markdown::fmt_verified(&l.solves),
                l.costs.iter().sum::<f64>(),
                l.slow.total,
                l.slow.first,
                l.slow.fallback,
                l.slow.iterations,
                l.slow.other
            );
        }
    }
    let _ = writeln!(
        s,
        "\nGrowth exponents p of a least-squares fit time ∝ N^p over N = {ns:?} (cold: the median over each N's cases; warm: the closed loop's p50):\n"
    );
    let _ = writeln!(s, "| backend | cold | warm |");
    let _ = writeln!(s, "|---|---|---|");
    for (name, p) in &f.cold_exponents {
        let w = f
            .warm_exponents
            .get(name)
            .map_or_else(|| "–".to_string(), |w| format!("{w:.2}"));
        let _ = writeln!(s, "| {name} | {p:.2} | {w} |");
    }
    if let Some(p) = &f.peers {
        s.push_str(&super::peers::markdown(p));
    }
    s.push_str(&targets(f));
    s
}

/// The closed loops' growth from N = 12 to 120 and sqp's tails at N = 12 and 120, measured in this
/// run (their ratios against the best peer are in the peers comparison).
fn targets(f: &FineSweep) -> String {
    use super::markdown::fmt_t;
    use std::fmt::Write as _;
    let mut s = String::new();
    let at =
        |n: usize| -> Vec<&FineCase> { f.cases.iter().filter(|c| c.horizon_steps == n).collect() };
    let n120 = at(120);
    if n120.is_empty() {
        return s;
    }
    let _ = writeln!(
        s,
        "\nThe closed loops' growth and tails at δ = h (their speed against the peers leads this file):\n"
    );
    let _ = writeln!(s, "| target | measured | value | required | met |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    let mut line = |what: String, measured: String, value: f64, req: String, met: bool| {
        let _ = writeln!(
            s,
            "| {what} | {measured} | {value:.2} | {req} | {} |",
            if value.is_finite() {
                if met {
                    "yes"
                } else {
                    "no"
                }
            } else {
                "–"
            }
        );
    };
    let lp = |k: BackendKind, n: usize| {
        f.closed_loop
            .iter()
            .find(|l| l.backend == k && l.horizon_steps == n)
    };
    for k in FINE_LOOP_BACKENDS {
        if let (Some(a), Some(b)) = (lp(k, 12), lp(k, 120)) {
            let p = fit_exponent(&[(12, a.latency.p50), (120, b.latency.p50)]);
            line(
                format!("{k}: growth of the warm p50 from N = 12 to N = 120 (exponent)"),
                format!("{} → {}", fmt_t(a.latency.p50), fmt_t(b.latency.p50)),
                p,
                format!("≤ {MAX_WARM_EXPONENT}"),
                p <= MAX_WARM_EXPONENT,
            );
        }
    }
    for n in [12, 120] {
        if let Some(l) = lp(BackendKind::SQP, n) {
            let t = l.latency.p99 / l.latency.p50;
            line(
                format!("sqp closed-loop tail p99 / p50, N = {n}"),
                format!("{} / {}", fmt_t(l.latency.p99), fmt_t(l.latency.p50)),
                t,
                format!("≤ {MAX_TAIL}"),
                t <= MAX_TAIL,
            );
        }
    }
    s
}
