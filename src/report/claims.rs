//! The claims of a run's report: each backend and critic mode of the run is a cell per horizon
//! (MPC's episodes on the same backend, matched by start and seed), tested as a study tests its
//! settings ([`crate::claims`]); the horizon claims pair the shortest and the longest horizon.

use crate::actor::Controller;
use crate::claims::{self, Cell, ClaimOptions, Claims, Excluded};
use crate::results::{CriticMode, EpisodeFile, RunData};

/// The least share of verified solves for a cell's verdicts to count.
pub const MIN_VERIFIED: f64 = 0.99;

/// The family of a run's claims.
pub const RUN_FAMILY: &str = "one claim across every backend and critic mode of the run at each horizon (the horizon claims: across every backend and critic mode, shortest horizon against longest); degenerate cells (N = 1) and cells below 99 % verified solves are in no family";

/// The claims of a run over its report's episodes (None when it has no RQL or SQL beside MPC).
pub fn of(data: &RunData) -> Option<Claims> {
    of_episodes(data, &|e| e.in_groups())
}

/// The claims of a run over the episodes `keep` selects (a learning chain's first or last).
pub fn of_episodes(data: &RunData, keep: &dyn Fn(&EpisodeFile) -> bool) -> Option<Claims> {
    let c = &data.config;
    let has = |ctl| c.controllers.contains(&ctl);
    if !has(Controller::Mpc) || !(has(Controller::Rql) || has(Controller::Sql)) {
        return None;
    }
    let mut cells: Vec<Cell> = Vec::new();
    let mut excluded = Vec::new();
    let mut pairs = Vec::new();
    for &b in &c.backends {
        for mode in [CriticMode::Online, CriticMode::Pretrained] {
            let mut at: Vec<usize> = Vec::new();
            for &h in &c.horizons_s {
                let label = format!("{b}, {} critic", mode.name());
                let mut cell = Cell {
                    label: label.clone(),
                    horizon_s: h,
                    ..Cell::default()
                };
                let mut solves = crate::runner::SolveCounts::default();
                for e in data.episodes.iter().filter(|e| keep(e)) {
                    let r = &e.result;
                    let want = if r.config.controller == Controller::Mpc {
                        CriticMode::None
                    } else {
                        mode
                    };
                    if r.config.backend != b
                        || e.mode != want
                        || e.horizon_ms() != crate::results::horizon_ms(h)
                    {
                        continue;
                    }
                    solves.merge(&r.solves);
                    cell.add(e.start, r, crate::episode::stabilisation_time(r));
                }
                // a mode that did not run here (pre-trained on another backend)
                if !cell.episodes.contains_key(&Controller::Rql)
                    && !cell.episodes.contains_key(&Controller::Sql)
                {
                    continue;
                }
                let reason = claims::degenerate_reason(cell.horizon_steps, &c.weights)
                    .map(|r| format!("degenerate: {r}"))
                    .or_else(|| {
                        solves
                            .success_rate
                            .partial_cmp(&MIN_VERIFIED)
                            .is_none_or(|o| o.is_lt())
                            .then(|| {
                                format!(
                                    "unreliable: {:.1} % of its solves verified, below {:.0} %",
                                    100.0 * solves.success_rate,
                                    100.0 * MIN_VERIFIED
                                )
                            })
                    });
                match reason {
                    Some(reason) => excluded.push(Excluded {
                        cell: label,
                        horizon_s: h,
                        reason,
                    }),
                    None => {
                        at.push(cells.len());
                        cells.push(cell);
                    }
                }
            }
            let h = |i: &usize| cells[*i].horizon_s;
            if let (Some(s), Some(l)) = (
                at.iter().min_by(|a, b| h(a).total_cmp(&h(b))),
                at.iter().max_by(|a, b| h(a).total_cmp(&h(b))),
            ) {
                if h(s) < h(l) {
                    pairs.push((*s, *l));
                }
            }
        }
    }
    let long_s = c
        .horizons_s
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let mut claims = claims::evaluate(&cells, &pairs, long_s, &ClaimOptions::default(), RUN_FAMILY);
    claims.excluded = excluded;
    Some(claims)
}
