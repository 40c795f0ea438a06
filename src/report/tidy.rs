//! Tidy tables beside `report.json`, for pandas or R: `episodes.csv` (one row per episode),
//! `steps.csv` (one row per control step) and `groups.csv` (one row per report group). Columns
//! and units are documented in `reports/README.md`.
//!
//! Numbers are written in Rust's shortest round-trip form (reading one back gives the same
//! `f64`); a missing or non-finite value is an empty cell, which pandas reads as NaN. Booleans
//! are `true`/`false`.

use crate::report::stabilisation_time;
use crate::results::report::Report;
use crate::results::{EpisodeFile, RunData};
use crate::runner::Status;

/// The cell of a number: empty when missing or not finite.
fn num(v: f64) -> String {
    if v.is_finite() {
        v.to_string()
    } else {
        String::new()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, num)
}

/// A CSV text of `header` and `rows`.
fn table(header: &[String], rows: impl Iterator<Item = Vec<String>>) -> std::io::Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)?;
    for r in rows {
        debug_assert_eq!(r.len(), header.len());
        w.write_record(&r)?;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    String::from_utf8(bytes).map_err(std::io::Error::other)
}

fn strings(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// The columns naming an episode, shared by `episodes.csv` and `steps.csv`.
const EPISODE_KEY: [&str; 9] = [
    "episode",
    "controller",
    "backend",
    "horizon_s",
    "horizon_steps",
    "critic",
    "start",
    "run",
    "learning_episode",
];

fn episode_key(e: &EpisodeFile) -> Vec<String> {
    let c = &e.result.config;
    vec![
        e.id.clone(),
        c.controller.name().to_string(),
        c.backend.name().to_string(),
        num(e.horizon_s),
        c.horizon_steps.to_string(),
        e.mode.name().to_string(),
        e.start.to_string(),
        e.run.to_string(),
        e.episode.to_string(),
    ]
}

/// The critic's diagnostics of an episode, the last columns of `episodes.csv` (empty for MPC and
/// for episode files written before them).
const CRITIC_EPISODE_COLUMNS: [&str; 7] = [
    "critic_weight_change_total",
    "critic_heldout_td_rms",
    "critic_heldout_td_trend",
    "critic_q_return_rms",
    "critic_q_return_corr",
    "critic_action_eig_min",
    "critic_action_eig_final",
];

/// The columns of `episodes.csv` (the study's adds `setting` in front).
pub fn episode_columns() -> Vec<String> {
    let mut header = strings(&EPISODE_KEY);
    header.extend(strings(&[
        "seed",
        "dt_s",
        "steps",
        "accumulated_cost",
        "control_effort",
        "final_distance_m",
        "final_heading_error_rad",
        "stabilised",
        "stabilisation_time_s",
        "latency_p50_s",
        "latency_p95_s",
        "latency_p99_s",
        "latency_max_s",
        "solves",
        "verified",
        "claimed_not_verified",
        "failures",
        "fallbacks",
    ]));
    header.extend(Status::ALL.iter().map(|s| format!("status_{}", s.label())));
    header.extend(strings(&CRITIC_EPISODE_COLUMNS));
    header
}

/// One episode's row of `episodes.csv`, in [`episode_columns`]' order.
pub fn episode_row(e: &EpisodeFile) -> Vec<String> {
    let r = &e.result;
    let stab = stabilisation_time(r);
    let mut row = episode_key(e);
    row.extend([
        r.config.seed.to_string(),
        num(r.config.dt),
        r.steps.to_string(),
        num(r.accumulated_cost),
        num(r.control_effort()),
        num(r.final_distance),
        num(r.final_heading_error),
        stab.is_some().to_string(),
        opt(stab),
        num(r.latency_s.p50),
        num(r.latency_s.p95),
        num(r.latency_s.p99),
        num(r.latency_s.max),
        r.solves.solves.to_string(),
        r.solves.verified.to_string(),
        r.solves.claimed_not_verified.to_string(),
        r.solves.failures.to_string(),
        r.fallbacks.to_string(),
    ]);
    row.extend(
        Status::ALL
            .iter()
            .map(|s| r.solves.claimed.get(s).copied().unwrap_or(0).to_string()),
    );
    let c = r.critic.as_ref();
    let q = c.and_then(|c| c.q_return.as_ref());
    row.extend([
        opt(c.and_then(|c| c.weight_change_total)),
        opt(c.and_then(|c| c.heldout_td_rms)),
        opt(c.and_then(|c| c.heldout_td_trend)),
        opt(q.map(|q| q.rms)),
        opt(q.and_then(|q| q.corr)),
        opt(c.and_then(|c| c.action_eig_min)),
        opt(c.and_then(|c| c.action_eig_final)),
    ]);
    row
}

/// A CSV text of a header and rows.
pub fn csv_text(
    header: &[String],
    rows: impl Iterator<Item = Vec<String>>,
) -> std::io::Result<String> {
    table(header, rows)
}

/// `episodes.csv`: one row per episode of the run (warm-up episodes included, critic `warmup`;
/// the report's groups leave them out).
pub fn episodes_csv(data: &RunData) -> std::io::Result<String> {
    table(&episode_columns(), data.episodes.iter().map(episode_row))
}

/// `steps.csv`: one row per control step of every episode.
pub fn steps_csv(data: &RunData) -> std::io::Result<String> {
    let mut header = strings(&EPISODE_KEY);
    header.extend(strings(&[
        "step",
        "t_s",
        "x_m",
        "y_m",
        "theta_rad",
        "v_mps",
        "omega_radps",
        "stage_cost",
        "objective",
        "solve_time_s",
        "status",
        "verified",
        "fallback",
        "iterations",
        "td_rms",
        "critic_weight_change",
        "critic_heldout_td",
        "critic_action_eig_min",
    ]));
    let rows = data.episodes.iter().flat_map(|e| {
        let key = episode_key(e);
        e.result.records.iter().enumerate().map(move |(k, r)| {
            let mut row = key.clone();
            row.extend([
                k.to_string(),
                num(r.t),
                num(r.state[0]),
                num(r.state[1]),
                num(r.state[2]),
                num(r.action[0]),
                num(r.action[1]),
                num(r.stage_cost),
                num(r.solve.objective),
                num(r.solve.solve_time_s),
                r.solve.status.label().to_string(),
                r.solve.verified.to_string(),
                r.fallback.to_string(),
                r.solve.iterations.to_string(),
                opt(r.td_rms),
                opt(r.critic_weight_change),
                opt(r.critic_heldout_td),
                opt(r.critic_action_eig_min),
            ]);
            row
        })
    });
    table(&header, rows)
}

/// `groups.csv`: one row per group of the report.
pub fn groups_csv(report: &Report) -> std::io::Result<String> {
    let header = strings(&[
        "controller",
        "backend",
        "horizon_s",
        "horizon_steps",
        "critic",
        "episodes",
        "cost_mean",
        "cost_std",
        "cost_min",
        "cost_max",
        "effort_mean",
        "effort_std",
        "stabilised",
        "stabilisation_time_mean_s",
        "final_distance_mean_m",
        "final_heading_error_mean_rad",
        "latency_p50_s",
        "latency_p95_s",
        "latency_p99_s",
        "latency_max_s",
        "latency_sgm_s",
        "deadline_s",
        "deadline_misses",
        "solves",
        "verified",
        "success_rate",
        "claimed_not_verified",
        "failures",
        "iterations_mean",
        "iterations_max",
        "fallbacks",
    ]);
    let rows = report.groups.iter().map(|g| {
        vec![
            g.controller.name().to_string(),
            g.backend.name().to_string(),
            num(g.horizon_s),
            g.horizon_steps.to_string(),
            g.critic.name().to_string(),
            g.episodes.to_string(),
            num(g.accumulated_cost.mean),
            num(g.accumulated_cost.std),
            num(g.accumulated_cost.min),
            num(g.accumulated_cost.max),
            num(g.control_effort.mean),
            num(g.control_effort.std),
            g.stabilised.to_string(),
            opt(g.stabilisation_time_s.as_ref().map(|s| s.mean)),
            num(g.final_distance.mean),
            num(g.final_heading_error.mean),
            num(g.latency_s.p50),
            num(g.latency_s.p95),
            num(g.latency_s.p99),
            num(g.latency_s.max),
            num(g.latency_s.sgm),
            num(g.deadline_s),
            g.deadline_misses.to_string(),
            g.solves.solves.to_string(),
            g.solves.verified.to_string(),
            num(g.success_rate),
            g.solves.claimed_not_verified.to_string(),
            g.solves.failures.to_string(),
            num(g.iterations_mean),
            g.iterations_max.to_string(),
            g.fallbacks.to_string(),
        ]
    });
    table(&header, rows)
}
