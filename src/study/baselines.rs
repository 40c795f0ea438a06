//! Learning against structure, in the primary run: at each primary setting, MPC with a fixed
//! terminal cost κ·ρ (RQL's objective with its critic frozen at Q̂ = κ·ρ, for a few κ) shows
//! whether any terminal cost does what RQL's learned critic does; RQL and SQL with their critic
//! frozen at the final weights of a warm-up episode (another seed from the same start) show
//! whether learning during the episode matters. Each baseline is compared with MPC and with
//! the learner it stands beside, paired by start and seed, with two-level intervals over starts.
//! Here are their experiments and rows; their form is [`crate::config::study::baselines`], a row
//! [`crate::results::study::BaselineRow`].

use std::collections::BTreeMap;

use crate::actor::Controller;
use crate::claims::{Cell, Metrics};
use crate::config::study::baselines::Baselines;
use crate::config::ExperimentConfig;
use crate::results::study::{BaselineKind, BaselineRow};
use crate::results::CriticMode;
use crate::results::RunData;
use crate::stats::{cluster_bootstrap, Interval};

/// Each controller's metrics per (start, seed).
pub type ByController = BTreeMap<Controller, BTreeMap<(usize, u64), Metrics>>;

/// One baseline's experiment at a setting.
pub(crate) struct Planned {
    /// The folder and setting id (the setting's id with the baseline's).
    pub id: String,
    /// What it is.
    pub kind: BaselineKind,
    /// Its experiment.
    pub experiment: ExperimentConfig,
}

/// The baselines' experiments at a setting of id `id` whose experiment is `e`.
pub(crate) fn plan(b: &Baselines, id: &str, e: &ExperimentConfig) -> Vec<Planned> {
    let mut out = Vec::new();
    for &kappa in &b.terminal_kappa {
        let mut x = e.clone();
        x.name = format!("{id}-terminal-k{kappa}");
        x.controllers = vec![Controller::Rql];
        x.critic_init = Some(crate::episode::CriticInit::RunningCost);
        x.critic_file = None;
        x.critic_frozen = Some(true);
        x.critic_init_scale = Some(kappa);
        out.push(Planned {
            id: x.name.clone(),
            kind: BaselineKind::Terminal { kappa },
            experiment: x,
        });
    }
    if b.frozen {
        let mut x = e.clone();
        x.name = format!("{id}-frozen");
        x.controllers = vec![Controller::Rql, Controller::Sql];
        x.pretrained_backends = x.backends.clone();
        x.critic_frozen = Some(true);
        out.push(Planned {
            id: x.name.clone(),
            kind: BaselineKind::Frozen,
            experiment: x,
        });
    }
    out
}

/// The metrics of a baseline's run: for a terminal cost its RQL episodes (frozen at κ·ρ), for
/// the frozen critics the pre-trained episodes of RQL and SQL; keyed by controller, then by
/// (start, seed).
pub(crate) fn metrics(kind: BaselineKind, data: &RunData) -> ByController {
    let mode = match kind {
        BaselineKind::Terminal { .. } => CriticMode::Online,
        BaselineKind::Frozen => CriticMode::Pretrained,
    };
    let mut out = ByController::new();
    for e in data
        .episodes
        .iter()
        .filter(|e| e.mode == mode && e.episode == 0)
    {
        let stab = crate::episode::stabilisation_time(&e.result);
        out.entry(e.result.config.controller).or_default().insert(
            (e.start, e.result.config.seed),
            Metrics::of(&e.result, stab),
        );
    }
    out
}

/// The mean of `a`'s costs, its paired difference from `b` over the pairs both have, as
/// two-level intervals over starts.
fn intervals(
    a: &BTreeMap<(usize, u64), Metrics>,
    b: Option<&BTreeMap<(usize, u64), Metrics>>,
    boot: (usize, u64, f64),
) -> (Interval, Option<Interval>) {
    let (n, seed, alpha) = boot;
    let by_start = |rows: Vec<(usize, f64)>| -> Vec<Vec<Vec<f64>>> {
        let mut m: BTreeMap<usize, Vec<Vec<f64>>> = BTreeMap::new();
        for (s, v) in rows {
            m.entry(s).or_default().push(vec![v]);
        }
        m.into_values().collect()
    };
    let mean = |v: &[f64]| v[0];
    let cost = cluster_bootstrap(
        &by_start(a.iter().map(|(k, m)| (k.0, m.cost)).collect()),
        &[&mean],
        n,
        seed,
        alpha,
    )[0];
    let diff = b.map(|b| {
        let rows = a
            .iter()
            .filter_map(|(k, m)| b.get(k).map(|r| (k.0, m.cost - r.cost)))
            .collect();
        cluster_bootstrap(&by_start(rows), &[&mean], n, seed + 1, alpha)[0]
    });
    (cost, diff)
}

fn stabilised(m: &BTreeMap<(usize, u64), Metrics>) -> [usize; 2] {
    [m.values().filter(|e| e.stabilised == 1.0).count(), m.len()]
}

/// Each (start, seed)'s metrics of one controller.
type PerEpisode = BTreeMap<(usize, u64), Metrics>;

/// A row to compute: what it is, its episodes and those of the learner it stands beside.
struct Entry<'a> {
    /// What the row is, in words.
    label: String,
    /// The baseline (None for the setting's own controllers).
    kind: Option<BaselineKind>,
    /// The controller whose episodes these are.
    controller: Controller,
    /// Its metrics.
    m: &'a PerEpisode,
    /// The learner's metrics, for a baseline.
    learner: Option<&'a PerEpisode>,
}

/// The row of `e` (the `k`-th of its setting, 1-based, which picks its bootstrap seeds)
/// against `mpc` and its learner.
fn row(cell: &Cell, mpc: &PerEpisode, e: Entry, k: u64, boot: (usize, u64, f64)) -> BaselineRow {
    let (cost, vs_mpc) = intervals(e.m, Some(mpc), (boot.0, boot.1 + 10 * k, boot.2));
    let vs_learner = e.learner.map(|l| {
        intervals(e.m, Some(l), (boot.0, boot.1 + 10 * k + 5, boot.2))
            .1
            .unwrap()
    });
    BaselineRow {
        horizon_s: cell.horizon_s,
        label: e.label,
        kind: e.kind,
        controller: e.controller,
        cost,
        stabilised: stabilised(e.m),
        vs_mpc: vs_mpc.unwrap(),
        vs_learner,
    }
}

/// The entries of the baselines' `runs`, in order, each beside its learner (`own`).
fn baseline_entries<'a>(
    runs: &'a [(BaselineKind, ByController)],
    own: &dyn Fn(Controller) -> &'a PerEpisode,
) -> Vec<Entry<'a>> {
    let mut out = Vec::new();
    for (kind, m) in runs {
        match kind {
            BaselineKind::Terminal { kappa } => {
                if let Some(r) = m.get(&Controller::Rql) {
                    out.push(Entry {
                        label: format!("MPC + terminal cost κ·ρ, κ = {kappa} (vs RQL)"),
                        kind: Some(*kind),
                        controller: Controller::Rql,
                        m: r,
                        learner: Some(own(Controller::Rql)),
                    });
                }
            }
            BaselineKind::Frozen => {
                for c in [Controller::Rql, Controller::Sql] {
                    if let Some(r) = m.get(&c) {
                        out.push(Entry {
                            label: format!(
                                "{}, critic frozen at a warm-up's final weights (vs online)",
                                c.name().to_uppercase()
                            ),
                            kind: Some(*kind),
                            controller: c,
                            m: r,
                            learner: Some(own(c)),
                        });
                    }
                }
            }
        }
    }
    out
}

/// The rows at one primary setting: its MPC, RQL and SQL (`cell`), then each baseline
/// (`runs`: kind and metrics), each against MPC and its learner.
pub(crate) fn rows(
    cell: &Cell,
    runs: &[(BaselineKind, ByController)],
    boot: (usize, u64, f64),
) -> Vec<BaselineRow> {
    let empty = BTreeMap::new();
    let own = |c: Controller| cell.episodes.get(&c).unwrap_or(&empty);
    let mpc = own(Controller::Mpc);
    let online = |label: &str, controller: Controller| Entry {
        label: label.into(),
        kind: None,
        controller,
        m: own(controller),
        learner: None,
    };
    let mut entries = vec![
        online("MPC", Controller::Mpc),
        online("RQL, critic learning online", Controller::Rql),
        online("SQL, critic learning online", Controller::Sql),
    ];
    entries.extend(baseline_entries(runs, &own));
    entries
        .into_iter()
        .zip(1u64..)
        .map(|(e, k)| row(cell, mpc, e, k, boot))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappas_are_checked_and_each_baseline_is_its_own_experiment() {
        let ok = Baselines {
            terminal_kappa: vec![2.0, 5.0],
            frozen: true,
        };
        ok.check("c").unwrap();
        for k in [vec![0.0], vec![f64::NAN], vec![2.0, 2.0], vec![1.0; 11]] {
            let b = Baselines {
                terminal_kappa: k,
                frozen: false,
            };
            let e = b.check("c").unwrap_err().to_string();
            assert!(e.contains("baselines.terminal_kappa"), "{e}");
        }
        let (base, _, _) = ExperimentConfig::source(None).unwrap();
        let p = plan(&ok, "s", &base);
        let ids: Vec<&str> = p.iter().map(|p| p.id.as_str()).collect();
        assert_eq!(ids, ["s-terminal-k2", "s-terminal-k5", "s-frozen"]);
        assert_eq!(p[1].experiment.critic_init_scale, Some(5.0));
        assert_eq!(p[1].experiment.controllers, [Controller::Rql]);
        assert!(p.iter().all(|p| p.experiment.critic_frozen == Some(true)));
        assert_eq!(p[2].experiment.pretrained_backends, base.backends);
        for x in &p {
            x.experiment.check(&x.id).unwrap();
        }
    }
}
