//! Probes: common states re-solved cold by every backend, for objective gaps and comparisons at
//! equal accuracy.

use std::collections::BTreeMap;

use mpcrl_solvers::BackendKind;

use crate::accuracy::{self, ColdSolve, EqualAccuracy};
use crate::actor::{ActorSpec, Controller};
use crate::config::ExperimentConfig;
use crate::cost::Critic;
use crate::error::HarnessError;
use crate::results::{CriticMode, EpisodeFile, ProbeGaps, ProbeKey};
use crate::runner::{gap, Stepper, StepperOptions};

/// The probes of a run: gaps per group, and one equal-accuracy comparison per horizon N.
pub(crate) fn probes(
    c: &ExperimentConfig,
    episodes: &[EpisodeFile],
) -> Result<(BTreeMap<ProbeKey, ProbeGaps>, Vec<EqualAccuracy>), HarnessError> {
    let mut out = BTreeMap::new();
    if c.probe_every == 0 {
        return Ok((out, Vec::new()));
    }
    let reference = c.backends[0];
    let mut gaps: BTreeMap<ProbeKey, (Vec<f64>, usize)> = BTreeMap::new();
    let mut sets: BTreeMap<usize, Vec<BTreeMap<BackendKind, ColdSolve>>> = BTreeMap::new();
    for e in episodes
        .iter()
        .filter(|e| e.run == 0 && e.result.config.backend == reference && e.in_groups())
    {
        let cfg = &e.result.config;
        let critic = e.result.critic.as_ref().map(|s| Critic {
            features: s.features,
            theta: s.theta.clone(),
        });
        let spec = cfg.actor_spec(critic);
        let mut steppers = probe_steppers(c, &spec, cfg.stationarity_tol)?;
        for r in e.result.records.iter().step_by(c.probe_every) {
            HarnessError::check_interrupt()?;
            let solves: BTreeMap<BackendKind, ColdSolve> = steppers
                .iter_mut()
                .map(|s| {
                    let (judged, trace) = s.traced_cold(r.state);
                    (s.kind(), ColdSolve { judged, trace })
                })
                .collect();
            let best = solves
                .values()
                .map(|s| s.judged.objective())
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min);
            for (k, s) in &solves {
                let g = gaps
                    .entry((cfg.controller, e.horizon_ms(), e.mode, *k))
                    .or_default();
                g.0.push(gap(s.judged.objective(), best));
                g.1 += usize::from(s.judged.verified());
            }
            sets.entry(cfg.horizon_steps).or_default().push(solves);
        }
    }
    for (key, (g, verified)) in gaps {
        out.insert(key, probe_gaps(&g, verified));
    }
    let comparisons = sets
        .into_iter()
        .map(|(n, problems)| {
            let reps = accuracy::representative(problems.len());
            accuracy::compare(
                format!("probes_n{n}"),
                format!("probes, N = {n} (cold solves of run-0 states)"),
                &problems,
                None,
                c.dt,
                &reps,
            )
        })
        .collect();
    Ok((out, comparisons))
}

/// One stepper per backend of the run, solving `spec`'s problems to the tolerance `tol`.
fn probe_steppers(
    c: &ExperimentConfig,
    spec: &ActorSpec,
    tol: f64,
) -> Result<Vec<Stepper>, HarnessError> {
    c.backends
        .iter()
        .map(|&k| {
            let opts = StepperOptions {
                settings: c.backend_settings(k)?,
                faults: None,
                deadline: None,
                tol,
                deadline_fallback: false,
            };
            Stepper::new(spec.clone(), &opts)
        })
        .collect::<Result<Vec<_>, _>>()
}

/// The summary of one group's gaps `g`, `verified` of them verified.
fn probe_gaps(g: &[f64], verified: usize) -> ProbeGaps {
    let finite: Vec<f64> = g.iter().copied().filter(|v| v.is_finite()).collect();
    ProbeGaps {
        probes: g.len(),
        mean: g.iter().sum::<f64>() / g.len() as f64,
        median: crate::stats::median(g),
        max: finite
            .iter()
            .copied()
            .fold(0.0, f64::max)
            .max(if finite.len() < g.len() {
                f64::INFINITY
            } else {
                0.0
            }),
        best: g.iter().filter(|v| **v <= 1e-9).count(),
        verified,
    }
}

/// The mean final critic of the online episodes of `controller` at horizon `h` on `backend` (the
/// critic the replay section uses, so that its RQL/SQL problems are not just MPC's).
pub(crate) fn learned_critic(
    episodes: &[EpisodeFile],
    controller: Controller,
    h: f64,
    backend: BackendKind,
) -> Option<Critic> {
    let eps: Vec<_> = episodes
        .iter()
        .filter(|e| {
            e.mode == CriticMode::Online
                && e.in_groups()
                && e.result.config.controller == controller
                && e.result.config.backend == backend
                && (e.horizon_s - h).abs() < 1e-9
        })
        .filter_map(|e| e.result.critic.as_ref())
        .collect();
    let first = eps.first()?;
    let mut theta = vec![0.0; first.theta.len()];
    for s in &eps {
        for (t, v) in theta.iter_mut().zip(&s.theta) {
            *t += v / eps.len() as f64;
        }
    }
    Some(Critic {
        features: first.features,
        theta,
    })
}
