//! The primary tests made again under other conditions, in the primary run: the critic search
//! (its candidates on episodes of their own, run before anything else) and the variants it and
//! `[robot_runs]` ask for — the primary settings under the chosen critic ("the claims under a
//! critic that learns"), and with each run's actuator drawn from the real robot's
//! per-recording identification ("runs like repeated robot runs").

use super::execute::{run_experiment, run_setting};
use super::run::{cell_of, unreliable, Gathered, StudyRun};
use super::search;
use crate::actor::Controller;
use crate::claims::Cell;
use crate::config::study::primary::PrimaryConfig;
use crate::config::ExperimentConfig;
use crate::error::HarnessError;
use crate::results::study::{Selection, Variant};

/// A variant's two settings as run, to be analysed once every episode is in.
pub(super) struct VariantRuns {
    name: &'static str,
    change: String,
    ids: [String; 2],
    cells: Vec<(String, Result<Cell, String>)>,
}

impl VariantRuns {
    /// The variant's primary tests over its two settings' cells.
    pub(super) fn analyse(self, c: &PrimaryConfig, seed: u64) -> Variant {
        let cells = self.cells;
        let p = super::primary::analyse(c, seed, self.ids, &|id| {
            cells.iter().find(|(i, _)| i == id).map_or_else(
                || Err(format!("setting {id} was not run")),
                |(_, r)| r.clone(),
            )
        });
        Variant::of(self.name, self.change, p)
    }
}

impl StudyRun<'_> {
    fn say(&self, line: &str) {
        if let Some(say) = self.opts.progress {
            say(line);
        }
    }

    /// The critic search: every candidate at the primary setting's two horizons, RQL and SQL
    /// from the search's own starts and seeds; the selection (None without a search, for a
    /// shard, or when no candidate's solves are verified).
    pub(super) fn run_search(
        &self,
        g: &mut Gathered,
        base: &ExperimentConfig,
        primary: &PrimaryConfig,
    ) -> Result<Option<Selection>, HarnessError> {
        let Some(x) = &primary.critic_search else {
            return Ok(None);
        };
        let starts = self.c.starts.clone().unwrap_or_else(|| base.starts.clone());
        x.check_apart(&self.opts.origin, &starts, base.seed)?;
        let mut scored = Vec::new();
        for (j, cand) in x.candidates.iter().enumerate() {
            let mut cells = Vec::new();
            let mut solves = crate::runner::SolveCounts::default();
            for s in primary.settings() {
                let s = cand.apply(&s);
                let id = format!("search-{}", s.id());
                let mut e = self.c.experiment(base, &s);
                e.name = id.clone();
                e.controllers = vec![Controller::Rql, Controller::Sql];
                e.starts = x.starts.clone();
                e.seed = x.seed;
                e.runs = x.runs;
                let origin = format!("{} (critic search {id})", self.opts.origin);
                e.check(&origin)?;
                self.say(&format!(
                    "study: critic search {}/{} {id} ({})",
                    j + 1,
                    x.candidates.len(),
                    cand.label()
                ));
                if let Some(data) = run_experiment(
                    self.opts,
                    &id,
                    &e,
                    &self.base_digest,
                    &mut g.counts,
                    &mut g.csv_rows,
                    &origin,
                )? {
                    for ep in data.episodes.iter().filter(|e| e.in_groups()) {
                        solves.merge(&ep.result.solves);
                    }
                    let cell = cell_of(&id, &data, s.horizon);
                    cells.push((id, cell));
                }
            }
            if let [(a, short), (b, long)] = &cells[..] {
                scored.push(search::score(
                    *cand,
                    [a.clone(), b.clone()],
                    [short, long],
                    solves.success_rate,
                ));
            }
        }
        if self.opts.shard.is_some() {
            return Ok(None);
        }
        Ok(search::select(scored, self.c.thresholds.min_verified))
    }

    /// Runs the variants' settings (a setting the study ran already is reused): under the
    /// critic `selection` chose, and with `[robot_runs]`'s drawn actuators (`draws`, loaded).
    pub(super) fn run_variants(
        &self,
        g: &mut Gathered,
        base: &ExperimentConfig,
        primary: &PrimaryConfig,
        selection: Option<&Selection>,
        draws: Option<&crate::plant::draws::Draws>,
    ) -> Result<Vec<VariantRuns>, HarnessError> {
        let mut out = Vec::new();
        if let Some(sel) = selection {
            let best = sel.scored[sel.best].candidate;
            let runs = primary.settings().map(|s| {
                let s = best.apply(&s);
                (s.id(), s.horizon, self.c.experiment(base, &s))
            });
            let change = format!(
                "the critic the search chose ({}; mean correlation with the return {:.2} on the search's episodes{})",
                best.label(),
                sel.scored[sel.best].score,
                if sel.learns {
                    ""
                } else {
                    ": below the threshold, no candidate learns"
                }
            );
            out.push(self.run_variant(g, "best-critic", change, runs)?);
        }
        if let (Some(d), Some(loaded)) = (&primary.robot_runs, draws) {
            let runs = primary.settings().map(|s| {
                let id = format!("{}-robot", s.id());
                let mut e = self.c.experiment(base, &s);
                e.name = id.clone();
                e.actuator_lag = None;
                e.plant = None;
                e.plant_draws = Some(d.clone());
                (id, s.horizon, e)
            });
            let shrunk = loaded.shrinkage.iter().filter(|r| r[2].is_finite()).count();
            let change = format!(
                "each (start, run) on its own robot: delay, lags and gains drawn from the per-recording identification ({}), the same robot for MPC, RQL and SQL; {}",
                d.identification,
                if shrunk == 0 {
                    "the recordings' point estimates as they are (they have no intervals to shrink by), so the runs differ at most as much as the recordings' estimates do: an upper bound on the robot's run-to-run spread, the noise-only primary table the lower one".to_string()
                } else {
                    format!("{shrunk} of 5 parameters shrunk toward the pooled value by their estimation error")
                }
            );
            out.push(self.run_variant(g, "robot-runs", change, runs)?);
        }
        Ok(out)
    }

    /// Runs (or reuses) a variant's two settings.
    fn run_variant(
        &self,
        g: &mut Gathered,
        name: &'static str,
        change: String,
        runs: [(String, f64, ExperimentConfig); 2],
    ) -> Result<VariantRuns, HarnessError> {
        let ids = [runs[0].0.clone(), runs[1].0.clone()];
        let mut cells = Vec::new();
        for (id, h, e) in runs {
            if let Some(known) = g.cell_for(&id) {
                cells.push((id, known));
                continue;
            }
            let origin = format!("{} (variant {name}, setting {id})", self.opts.origin);
            e.check(&origin)?;
            self.say(&format!("study: variant {name} {id}"));
            if let Some((cell, _, share)) = run_setting(
                self.opts,
                (&id, h),
                &e,
                &self.base_digest,
                &mut g.counts,
                &mut g.csv_rows,
                &origin,
            )? {
                let min = self.c.thresholds.min_verified;
                let r = if share >= min {
                    Ok(cell)
                } else {
                    Err(unreliable(&id, share))
                };
                cells.push((id, r));
            }
        }
        Ok(VariantRuns {
            name,
            change,
            ids,
            cells,
        })
    }
}
