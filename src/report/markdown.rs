//! Markdown tables of a report.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::accuracy::EqualAccuracy;
use crate::results::report::{Report, STABLE_DISTANCE_M, STABLE_HEADING_RAD};
use crate::runner::{SolveCounts, Status};
use crate::stats::SGM_SHIFT_S;

/// `converged 3990, failed 10`.
pub fn fmt_status(m: &BTreeMap<Status, u64>) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `99.2 % (12 claimed, not verified)`: the verified success rate.
pub fn fmt_verified(c: &SolveCounts) -> String {
    let mut s = format!("{:.1} %", 100.0 * c.success_rate);
    if c.claimed_not_verified > 0 {
        let _ = write!(s, " ({} claimed, not verified)", c.claimed_not_verified);
    }
    s
}

fn ms(t: f64) -> String {
    format!("{:.3}", t * 1e3)
}

/// The equal-accuracy tables of `list`.
pub fn accuracy_tables(list: &[EqualAccuracy]) -> String {
    let mut s = String::new();
    for a in list {
        let _ = writeln!(
            s,
            "\n#### {} — {} problems, unsolved charged at {} ms\n",
            a.source,
            a.problems,
            a.time_limit_s * 1e3
        );
        let _ = writeln!(
            s,
            "| backend | ε | solved | time to ε, median [ms] | sgm [ms] | fastest on |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for row in &a.epsilons {
            for (k, b) in &row.backends {
                let fastest = b.profile.iter().filter(|p| p[0] <= 1.0 + 1e-12).count();
                let _ = writeln!(
                    s,
                    "| {k} | {:.0e} | {}/{} | {} | {} | {} |",
                    row.epsilon,
                    b.solved,
                    a.problems,
                    b.median_s.map_or("–".into(), ms),
                    ms(b.sgm_s),
                    fastest
                );
            }
        }
    }
    s
}

/// A horizon in seconds as written in the experiment (0.18, 1.2), without round-off digits.
fn secs(v: f64) -> String {
    format!("{}", (v * 1e6).round() / 1e6)
}

/// Markdown tables of a report.
pub fn summarize(r: &Report) -> String {
    let mut s = String::new();
    let e = &r.environment;
    let _ = writeln!(
        s,
        "## Report {} (schema {}, mpcrl {}, commit {})\n",
        crate::escape::markdown(&r.name),
        r.schema_version,
        e.mpcrl_version,
        e.git_commit.chars().take(10).collect::<String>()
    );
    let _ = writeln!(
        s,
        "{} × {} cores, {} job(s), {}; {} episodes ({} computed, {} reused). Latency in ms; sgm = shifted geometric mean (shift {} ms); stab. = stays within {} m and {} rad for at least the last {} s (an entry later is censored); verified = the harness's own check (finite, in bounds, objective re-evaluated, scale-invariant stationarity ≤ {:e}) over all solves.\n",
        e.cpu_model, e.cores, e.jobs, e.created, r.episodes.total, r.episodes.computed, r.episodes.reused,
        SGM_SHIFT_S * 1e3, STABLE_DISTANCE_M, STABLE_HEADING_RAD, crate::episode::HOLD_S, r.settings.stationarity_tol
    );
    let _ = writeln!(s, "| horizon | controller | critic | backend | cost mean ± std | min … max | stab. | stab. time [s] | final dist [m] | p50 | p95 | p99 | max | sgm | misses | verified | failures | gap mean / max | claimed statuses |");
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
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
        let l = &g.latency_s;
        let _ = writeln!(
            s,
            "| {} s (N={}) | {} | {} | {} | {:.2} ± {:.2} | {:.2} … {:.2} | {}/{} | {} | {:.3} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            secs(g.horizon_s), g.horizon_steps, g.controller, g.critic.name(), g.backend, g.accumulated_cost.mean, g.accumulated_cost.std, g.accumulated_cost.min, g.accumulated_cost.max,
            g.stabilised, g.episodes, stab, g.final_distance.mean, ms(l.p50), ms(l.p95), ms(l.p99), ms(l.max),
            ms(l.sgm), g.deadline_misses, fmt_verified(&g.solves), g.solves.failures, gap, fmt_status(&g.solves.claimed)
        );
    }
    if let Some(c) = &r.claims {
        let _ = writeln!(s, "\n### The paper's claims as hypotheses\n");
        s.push_str(&crate::claims::markdown(c, None, &|l| l.to_string()));
    }
    if let Some(b) = &r.baseline {
        let _ = writeln!(s, "\n### The claims' verdicts against the baseline\n");
        s.push_str(&crate::claims::compare::markdown(b, &|l| l.to_string()));
    }
    critic_diagnostics(&mut s, r);
    if let Some(l) = &r.learning {
        s.push_str(&super::learning::markdown(l));
    }
    replay_table(&mut s, r);
    per_start_table(&mut s, r);
    live_table(&mut s, r);
    if !r.accuracy.is_empty() {
        let _ = writeln!(
            s,
            "\n### At equal accuracy: time to reach ε of the best known objective (cold solves)\n"
        );
        s.push_str(&accuracy_tables(&r.accuracy));
    }
    s.push_str(&sources_table(&r.settings.experiment.sources));
    s
}

/// The critic diagnostics per group (groups with a critic).
fn critic_diagnostics(s: &mut String, r: &Report) {
    let diag: Vec<&crate::results::report::Group> = r
        .groups
        .iter()
        .filter(|g| {
            g.critic_stats
                .as_ref()
                .is_some_and(|c| c.diagnostics.is_some())
        })
        .collect();
    if !diag.is_empty() {
        let _ = writeln!(
            s,
            "\n### Critic diagnostics (means over each group's episodes; per episode in episodes.csv)\n\n| horizon | controller | critic | backend | Σ‖Δϑ‖ | held-out TD rms | rms(Q̂ − return) | corr(Q̂, return) | min eig of the action block | episodes with an indefinite action block |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        let f = crate::claims::fmt_num;
        for g in diag {
            let d = g
                .critic_stats
                .as_ref()
                .and_then(|c| c.diagnostics.as_ref())
                .expect("filtered");
            let _ = writeln!(
                s,
                "| {} s | {} | {} | {} | {} | {} | {} | {} | {} | {} of {} |",
                secs(g.horizon_s),
                g.controller,
                g.critic.name(),
                g.backend,
                f(d.weight_change_total_mean),
                f(d.heldout_td_rms_mean),
                f(d.q_return_rms_mean),
                f(d.q_return_corr_mean),
                f(d.action_eig_min),
                d.indefinite_episodes,
                d.episodes
            );
        }
    }
}

/// The replay: per controller, horizon and backend.
fn replay_table(s: &mut String, r: &Report) {
    if !r.replay.is_empty() {
        let _ = writeln!(
            s,
            "\n### Replay over {} (identical states for every backend, warm-started)\n",
            crate::escape::markdown(&r.replay[0].dataset)
        );
        let _ = writeln!(s, "| horizon | controller | backend | states | p50 | p95 | max | verified | failures | gap mean | gap max | best | claimed statuses |");
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for g in &r.replay {
            for (b, x) in &g.backends {
                let l = &x.latency_s;
                let _ = writeln!(
                    s,
                    "| {} s | {} | {} | {} | {} | {} | {} | {} | {} | {:.1e} | {:.1e} | {} | {} |",
                    secs(g.horizon_s),
                    g.controller,
                    b,
                    g.states,
                    ms(l.p50),
                    ms(l.p95),
                    ms(l.max),
                    fmt_verified(&x.solves),
                    x.solves.failures,
                    x.gap_mean,
                    x.gap_max,
                    x.best_count,
                    fmt_status(&x.solves.claimed)
                );
            }
        }
    }
}

/// The link and live timings of a run on a robot, with each group's control effort.
fn live_table(s: &mut String, r: &Report) {
    let Some(l) = &r.live else { return };
    let _ = writeln!(
        s,
        "\n### On the robot (`mpcrl drive`; effort = Σ(v² + ω²)·δ; latency from the odometry's stamp to the command sent)\n"
    );
    let _ = writeln!(
        s,
        "| domain | network | command | odometry | received | sent | clamped | deadline [ms] | misses | effort | odom→command p50 / p95 / p99 / max [ms] | oldest odometry used [ms] |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let effort: Vec<String> = r
        .groups
        .iter()
        .map(|g| format!("{:.3}", g.control_effort.mean))
        .collect();
    let e2e = l.odom_to_command_s.map_or("–".to_string(), |q| {
        q.map(|x| format!("{:.1}", 1e3 * x)).join(" / ")
    });
    let _ = writeln!(
        s,
        "| {} | {} | {} ({}) | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} |",
        l.domain,
        crate::escape::markdown(&l.network),
        crate::escape::markdown(&l.cmd_topic),
        crate::escape::markdown(&l.cmd_type),
        crate::escape::markdown(&l.odom_topic),
        l.odometry_received,
        l.commands_sent,
        l.commands_clamped,
        l.deadline_s
            .map_or("–".to_string(), |d| format!("{:.1}", 1e3 * d)),
        l.deadline_misses,
        effort.join(", "),
        e2e,
        1e3 * l.max_odometry_age_s
    );
}

/// Per start, as the paper averages.
fn per_start_table(s: &mut String, r: &Report) {
    if !r.per_start.is_empty() {
        let _ = writeln!(
            s,
            "\n### Per start, as the paper averages (mean over runs; effort = Σ(v² + ω²)·δ)\n"
        );
        let _ = writeln!(
            s,
            "| horizon | backend | RQL/SQL critic | start | runs | MPC | RQL | SQL | effort MPC | effort RQL | effort SQL |\n|---|---|---|---|---|---|---|---|---|---|---|"
        );
        let f =
            |v: Option<f64>, d: usize| v.map_or_else(|| "–".to_string(), |v| format!("{v:.d$}"));
        for p in &r.per_start {
            let _ = writeln!(
                s,
                "| {} s | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                secs(p.horizon_s),
                p.backend,
                p.critic.name(),
                p.start,
                p.runs,
                f(p.cost[0], 2),
                f(p.cost[1], 2),
                f(p.cost[2], 2),
                f(p.effort[0], 3),
                f(p.effort[1], 3),
                f(p.effort[2], 3)
            );
        }
    }
}

/// The settings' sources (the experiment's `[sources]`), when it names any.
pub fn sources_table(sources: &crate::config::sources::Sources) -> String {
    use crate::config::sources::{by_kind, SETTINGS};
    let mut s = String::new();
    if sources.is_empty() {
        return s;
    }
    let _ = writeln!(s, "\n### Where the settings come from\n");
    for (kind, names) in by_kind(sources) {
        let list = if names.is_empty() {
            "none".to_string()
        } else {
            names
                .iter()
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(s, "- {} ({}): {list}", kind.phrase(), names.len());
    }
    let _ = writeln!(
        s,
        "\n| setting | source | what supports it |\n|---|---|---|"
    );
    for name in SETTINGS {
        if let Some(src) = sources.get(*name) {
            let _ = writeln!(
                s,
                "| `{name}` | {} | {} |",
                src.kind.phrase(),
                crate::escape::markdown(&src.note)
            );
        }
    }
    s
}
