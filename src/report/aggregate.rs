//! Aggregation: episodes, probes and replays of a run into the report's groups and findings.

use std::collections::BTreeMap;

use mpcrl_solvers::{BackendKind, BackendSettings};

use crate::actor::Controller;
use crate::config::ExperimentConfig;
use crate::environment::environment;
use crate::input::InputError;
use crate::results::report::{
    CriticDiagnostics, CriticStats, FindingRow, Group, ReplayGroup, Report, Settings,
    SCHEMA_VERSION, STABLE_DISTANCE_M, STABLE_HEADING_RAD,
};
use crate::results::{CriticMode, EpisodeFile, ProbeGaps, RunData};
use crate::runner::SolveCounts;
use crate::stats::{Latency, Summary, SGM_SHIFT_S};

pub use crate::episode::stabilisation_time;

#[cfg(test)]
mod tests;

fn summary_of(eps: &[&EpisodeFile], f: impl Fn(&EpisodeFile) -> f64) -> Summary {
    let v: Vec<f64> = eps.iter().map(|e| f(e)).collect();
    Summary::of(&v).expect("a group has at least one episode")
}

fn critic_stats(c: &ExperimentConfig, eps: &[&EpisodeFile]) -> CriticStats {
    let secs = c.duration.ceil().min(1e6) as usize;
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
    let nf = eps[0].result.critic.as_ref().map_or(0, |s| s.theta.len());
    let mut mean = vec![0.0; nf];
    for e in eps {
        if let Some(s) = &e.result.critic {
            for (m, v) in mean.iter_mut().zip(&s.theta) {
                *m += v / eps.len() as f64;
            }
        }
    }
    let critics = || eps.iter().filter_map(|e| e.result.critic.as_ref());
    let with: Vec<&crate::episode::CriticSummary> = critics()
        .filter(|c| c.weight_change_total.is_some())
        .collect();
    let mean_of = |f: &dyn Fn(&crate::episode::CriticSummary) -> Option<f64>| {
        let v: Vec<f64> = with
            .iter()
            .filter_map(|c| f(c))
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let diagnostics = (!with.is_empty()).then(|| CriticDiagnostics {
        episodes: with.len(),
        weight_change_total_mean: mean_of(&|c| c.weight_change_total),
        heldout_td_rms_mean: mean_of(&|c| c.heldout_td_rms),
        q_return_rms_mean: mean_of(&|c| c.q_return.as_ref().map(|q| q.rms)),
        q_return_corr_mean: mean_of(&|c| c.q_return.as_ref().and_then(|q| q.corr)),
        action_eig_min: with
            .iter()
            .filter_map(|c| c.action_eig_min)
            .fold(f64::NAN, f64::min),
        indefinite_episodes: with
            .iter()
            .filter(|c| c.action_eig_min.is_some_and(|e| e < 0.0))
            .count(),
    });
    CriticStats {
        diagnostics,
        td_rms_over_time: sums
            .iter()
            .enumerate()
            .filter(|(_, (_, n))| *n > 0)
            .map(|(i, (s, n))| [i as f64, s / *n as f64])
            .collect(),
        final_theta_mean: mean,
        updates: critics().map(|s| s.updates).sum(),
        rejected: critics().map(|s| s.rejected).sum(),
    }
}

fn group_of(c: &ExperimentConfig, eps: &[&EpisodeFile], gap: Option<ProbeGaps>) -> Group {
    let cfg = &eps[0].result.config;
    let stab: Vec<f64> = eps
        .iter()
        .filter_map(|e| stabilisation_time(&e.result))
        .collect();
    let times: Vec<f64> = eps
        .iter()
        .flat_map(|e| e.result.records.iter().map(|r| r.solve.solve_time_s))
        .collect();
    let mut solves = SolveCounts::default();
    for e in eps {
        solves.merge(&e.result.solves);
    }
    let its: Vec<u64> = eps
        .iter()
        .flat_map(|e| e.result.records.iter().map(|r| r.solve.iterations))
        .collect();
    Group {
        controller: cfg.controller,
        backend: cfg.backend,
        horizon_ms: eps[0].horizon_ms(),
        horizon_s: eps[0].horizon_s,
        horizon_steps: cfg.horizon_steps,
        critic: eps[0].mode,
        episodes: eps.len(),
        accumulated_cost: summary_of(eps, |e| e.result.accumulated_cost),
        control_effort: summary_of(eps, |e| e.result.control_effort()),
        stabilisation_time_s: Summary::of(&stab),
        stabilised: stab.len(),
        final_distance: summary_of(eps, |e| e.result.final_distance),
        final_heading_error: summary_of(eps, |e| e.result.final_heading_error),
        latency_s: Latency::of(&times),
        deadline_s: cfg.dt,
        deadline_misses: times.iter().filter(|t| **t > cfg.dt).count(),
        success_rate: solves.success_rate,
        solves,
        iterations_mean: its.iter().sum::<u64>() as f64 / its.len().max(1) as f64,
        iterations_max: its.iter().copied().max().unwrap_or(0),
        fallbacks: eps.iter().map(|e| e.result.fallbacks).sum(),
        objective_gap: gap,
        critic_stats: cfg.controller.uses_critic().then(|| critic_stats(c, eps)),
    }
}

fn findings(c: &ExperimentConfig, groups: &[Group]) -> Vec<FindingRow> {
    let mut finding = Vec::new();
    for &h in &c.horizons_s {
        let ms = crate::config::horizon_ms(h);
        for &b in &c.backends {
            for mode in [CriticMode::Online, CriticMode::Pretrained] {
                let get = |ctl: Controller, m: CriticMode| {
                    groups
                        .iter()
                        .find(|g| {
                            g.controller == ctl
                                && g.backend == b
                                && g.horizon_ms == ms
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
                        backend: b,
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
    finding
}

/// Costs and efforts averaged per start (over its runs), on the first backend.
fn per_start(c: &ExperimentConfig, data: &RunData) -> Vec<crate::results::report::StartRow> {
    let Some(&backend) = c.backends.first() else {
        return Vec::new();
    };
    let ctls = [Controller::Mpc, Controller::Rql, Controller::Sql];
    let mut rows = Vec::new();
    for &h in &c.horizons_s {
        let ms = crate::config::horizon_ms(h);
        for mode in [CriticMode::Online, CriticMode::Pretrained] {
            for start in 0..c.starts.len() {
                let mut cost = [None; 3];
                let mut effort = [None; 3];
                let mut runs = 0;
                for (i, ctl) in ctls.iter().enumerate() {
                    let want = if *ctl == Controller::Mpc {
                        CriticMode::None
                    } else {
                        mode
                    };
                    let eps: Vec<&EpisodeFile> = data
                        .episodes
                        .iter()
                        .filter(|e| {
                            let cfg = &e.result.config;
                            cfg.controller == *ctl
                                && cfg.backend == backend
                                && e.mode == want
                                && e.start == start
                                && e.horizon_ms() == ms
                        })
                        .collect();
                    if eps.is_empty() {
                        continue;
                    }
                    let n = eps.len() as f64;
                    cost[i] = Some(eps.iter().map(|e| e.result.accumulated_cost).sum::<f64>() / n);
                    effort[i] =
                        Some(eps.iter().map(|e| e.result.control_effort()).sum::<f64>() / n);
                    runs = runs.max(eps.len());
                }
                // a row where the critic mode ran (RQL or SQL present)
                if cost[1].is_some() || cost[2].is_some() {
                    rows.push(crate::results::report::StartRow {
                        horizon_s: h,
                        backend,
                        critic: mode,
                        start,
                        runs,
                        cost,
                        effort,
                    });
                }
            }
        }
    }
    rows
}

/// The timing note of a report of `jobs` parallel episodes.
pub fn timing_note(jobs: usize) -> String {
    format!(
        "Latency is the wall time of each actor solve alone (problem set-up, verification, critic \
         update and plant excluded; workspaces are prepared before timing), measured with \
         std::time::Instant. This run had {jobs} parallel episode(s) on a machine with {} logical \
         core(s): with more than one job the episodes share caches, memory bandwidth and the cores, \
         so latencies are higher and noisier than those of a serial run (--jobs 1); costs, \
         statuses and iterations do not depend on it. Shifted geometric means use a shift of \
         {SGM_SHIFT_S} s.",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    )
}

/// Aggregates a run into a report; `Err` when a backend's configured settings do not read.
pub fn build(data: &RunData, jobs: usize) -> Result<Report, InputError> {
    let c = &data.config;
    let mut keys: BTreeMap<(u32, Controller, CriticMode, usize), Vec<&EpisodeFile>> =
        BTreeMap::new();
    // order: horizon, controller, critic mode, then backend in the configured order
    let pos = |b: BackendKind| {
        c.backends
            .iter()
            .position(|k| *k == b)
            .unwrap_or(usize::MAX)
    };
    for e in data.episodes.iter().filter(|e| e.in_groups()) {
        let cfg = &e.result.config;
        keys.entry((e.horizon_ms(), cfg.controller, e.mode, pos(cfg.backend)))
            .or_default()
            .push(e);
    }
    let groups: Vec<Group> = keys
        .values()
        .map(|eps| {
            let cfg = &eps[0].result.config;
            let key = (
                cfg.controller,
                eps[0].horizon_ms(),
                eps[0].mode,
                cfg.backend,
            );
            group_of(c, eps, data.probes.get(&key).cloned())
        })
        .collect();
    let backends: BTreeMap<BackendKind, BackendSettings> = c
        .backends
        .iter()
        .map(|&k| Ok((k, c.backend_settings(k)?)))
        .collect::<Result<_, InputError>>()?;
    let bounds_handling = backends
        .iter()
        .map(|(k, s)| (*k, s.bounds_handling()))
        .collect();
    let replay = data
        .replays
        .iter()
        .map(|(ctl, h, r)| ReplayGroup {
            controller: *ctl,
            horizon_ms: crate::config::horizon_ms(*h),
            horizon_s: *h,
            dataset: r.dataset.source.clone(),
            states: r.dataset.states,
            backends: r.summary.clone(),
        })
        .collect();
    Ok(Report {
        schema_version: SCHEMA_VERSION,
        name: c.name.clone(),
        environment: environment(jobs),
        provenance: data.provenance.clone(),
        settings: Settings {
            experiment: c.clone(),
            backends,
            bounds_handling,
            stabilisation_tolerance: [STABLE_DISTANCE_M, STABLE_HEADING_RAD],
            stationarity_tol: c.stationarity_tol(),
        },
        timing_note: timing_note(jobs),
        episodes: data.counts.clone(),
        paper_finding: findings(c, &groups),
        claims: super::claims::of(data),
        baseline: None,
        learning: super::learning::of(data),
        per_start: per_start(c, data),
        groups,
        replay,
        accuracy: data.accuracy.clone(),
        live: data.live.clone(),
    })
}
