//! The learning section of a run with `learning_episodes` = K: the accumulated cost against the
//! episode index of the chains (mean over starts and runs, two-level bootstrap interval), per
//! controller, backend and horizon, and the claims at the first and at the last episode.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;

use crate::actor::Controller;
use crate::claims::ClaimOptions;
use crate::results::report::{Learning, LearningPoint};
use crate::results::{CriticMode, RunData};
use crate::stats::cluster_bootstrap;

/// The learning section of a run (None without `learning_episodes`).
pub fn of(data: &RunData) -> Option<Learning> {
    let k = data.config.learning_episodes?;
    let o = ClaimOptions::default();
    type Key = (u32, Controller, usize, usize);
    type ByStart = BTreeMap<usize, Vec<Vec<f64>>>;
    let mut costs: BTreeMap<Key, (f64, ByStart)> = BTreeMap::new();
    let pos = |b: BackendKind| {
        data.config
            .backends
            .iter()
            .position(|x| *x == b)
            .unwrap_or(0)
    };
    for e in data
        .episodes
        .iter()
        .filter(|e| matches!(e.mode, CriticMode::Online | CriticMode::None))
    {
        let c = &e.result.config;
        let entry = costs
            .entry((e.horizon_ms(), c.controller, pos(c.backend), e.episode))
            .or_insert_with(|| (e.horizon_s, BTreeMap::new()));
        entry
            .1
            .entry(e.start)
            .or_default()
            .push(vec![e.result.accumulated_cost]);
    }
    let points = costs
        .into_iter()
        .enumerate()
        .map(
            |(i, ((_, controller, b, episode), (horizon_s, by_start)))| {
                let clusters: Vec<Vec<Vec<f64>>> = by_start.into_values().collect();
                let cost = cluster_bootstrap(
                    &clusters,
                    &[&|v: &[f64]| v[0]],
                    o.bootstrap,
                    o.seed.wrapping_add(i as u64),
                    o.alpha,
                )[0];
                LearningPoint {
                    controller,
                    backend: data.config.backends[b],
                    horizon_s,
                    episode,
                    cost,
                }
            },
        )
        .collect();
    let at = |j: usize| {
        super::claims::of_episodes(data, &|e| {
            e.episode == j && matches!(e.mode, CriticMode::Online | CriticMode::None)
        })
    };
    Some(Learning {
        episodes: k,
        points,
        first: at(0),
        last: at(k - 1),
    })
}

/// The learning section as Markdown: the cost table against the episode index, then the claims'
/// families at the first and at the last episode side by side.
pub fn markdown(l: &Learning) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\n### Learning across episodes ({} episodes a chain, each starting from the critic the previous one ended with)\n",
        l.episodes
    );
    let _ = writeln!(
        s,
        "Mean accumulated cost [95 % two-level interval, starts as clusters] against the episode index:\n"
    );
    let mut rows: BTreeMap<(u32, String, String), Vec<&LearningPoint>> = BTreeMap::new();
    for p in &l.points {
        rows.entry((
            crate::config::horizon_ms(p.horizon_s),
            p.backend.name().to_string(),
            p.controller.name().to_string(),
        ))
        .or_default()
        .push(p);
    }
    // one row per episode index, one column per (horizon, backend, controller)
    let cols: Vec<_> = rows.iter().collect();
    let _ = write!(s, "| episode |");
    for ((_, b, ctl), ps) in &cols {
        let _ = write!(s, " {ctl}, {} s, {b} |", ps[0].horizon_s);
    }
    let _ = writeln!(s, "\n|---|{}", "---|".repeat(cols.len()));
    for j in 0..l.episodes {
        let _ = write!(s, "| {} |", j + 1);
        for (_, ps) in &cols {
            match ps.iter().find(|p| p.episode == j) {
                Some(p) => {
                    let _ = write!(
                        s,
                        " {:.1} [{:.1}, {:.1}] |",
                        p.cost.estimate, p.cost.lo, p.cost.hi
                    );
                }
                None => s.push_str(" – |"),
            }
        }
        let _ = writeln!(s);
    }
    if let (Some(a), Some(b)) = (&l.first, &l.last) {
        let _ = writeln!(
            s,
            "\nThe claims at the first and at the last episode (raw holds / fails / undecided; Holm-corrected):\n\n| hypothesis | claim | first: raw | first: Holm | last: raw | last: Holm |\n|---|---|---|---|---|---|"
        );
        let c3 = |c: [usize; 3]| format!("{} / {} / {}", c[0], c[1], c[2]);
        for (fa, fb) in a.families.iter().zip(&b.families) {
            let _ = writeln!(
                s,
                "| `{}` | {} | {} | {} | {} | {} |",
                fa.hypothesis.id(),
                fa.claim,
                c3(fa.raw),
                c3(fa.corrected),
                c3(fb.raw),
                c3(fb.corrected)
            );
        }
        let _ = writeln!(s, "\n**At the last episode:**\n");
        s.push_str(&crate::claims::markdown(b, None, &|l| l.to_string()));
    }
    s
}
