//! The claims of a run's report: each critic mode of the run's primary backend (its first) is a
//! cell per horizon (MPC's episodes on the same backend, matched by start and seed), tested as a
//! study tests its settings ([`crate::claims`]); the horizon claims pair the shortest and the
//! longest horizon. A family counts settings, not backends: the other backends solve the same
//! problems, so their tests are made apart and shown as agreeing or disagreeing with the
//! primary backend's verdict ([`Claims::agreement`]).

use crate::actor::Controller;
use crate::claims::{self, Cell, ClaimOptions, Claims, Excluded};
use crate::results::{CriticMode, EpisodeFile, RunData};

/// The least share of verified solves for a cell's verdicts to count.
pub const MIN_VERIFIED: f64 = 0.99;

/// The family of a run's claims.
pub const RUN_FAMILY: &str = "one claim across the critic modes and horizons of the run's primary backend (its first; the horizon claims: across its critic modes, shortest horizon against longest); the other backends are tested apart and shown as agreeing or not; degenerate cells (N = 1) and cells below 99 % verified solves are in no family";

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
    let long_s = c
        .horizons_s
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let mut primary: Option<Claims> = None;
    let mut agreement = Vec::new();
    let mut excluded = Vec::new();
    for &b in &c.backends {
        let (cells, pairs) = cells_of(data, keep, b, &mut excluded);
        let claims = claims::evaluate(&cells, &pairs, long_s, &ClaimOptions::default(), RUN_FAMILY);
        match &primary {
            None => primary = Some(claims),
            Some(p) => agreement.extend(claims::agreement_of(p, &claims, &b.to_string())),
        }
    }
    let mut claims = primary?;
    claims.excluded = excluded;
    claims.agreement = agreement;
    Some(claims)
}

/// The cells (and horizon pairs) of backend `b`: one per critic mode and horizon; the cells kept
/// out are added to `excluded`.
fn cells_of(
    data: &RunData,
    keep: &dyn Fn(&EpisodeFile) -> bool,
    b: crate::solvers::BackendKind,
    excluded: &mut Vec<Excluded>,
) -> (Vec<Cell>, Vec<(usize, usize)>) {
    let c = &data.config;
    let mut cells: Vec<Cell> = Vec::new();
    let mut pairs = Vec::new();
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
                    || e.horizon_ms() != crate::config::horizon_ms(h)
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
    (cells, pairs)
}
