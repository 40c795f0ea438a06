//! The study's outputs: study.md, study.json, episodes.csv, the forest plot and the page.

use std::fmt::Write as _;
use std::path::Path;

use crate::claims::{fmt_num, Hypothesis};
use crate::config::study::Design;
use crate::results::study::{Primary, PrimaryRow, Setting, SettingStatus, Study};

/// The study's Markdown: the claims (families, every test, per start), the settings kept out of
/// the verdicts, and every setting's mean costs.
pub fn markdown(st: &Study) -> String {
    let mut s = String::new();
    summary(&mut s, st);
    primary_section(&mut s, st);
    claims_section(&mut s, st);
    outside_verdicts(&mut s, st);
    stabilisation_table(&mut s, st);
    cost_table(&mut s, st);
    s
}

/// Per horizon, prediction step and control period: how many settings were run there, and how
/// many of each controller's episodes stabilised in them: whether anything can stabilise there.
fn stabilisation_table(s: &mut String, st: &Study) {
    use std::collections::BTreeMap;
    let base_dt = st.base_dt;
    /// N, settings, and per controller [stabilised, episodes].
    type Row = (usize, usize, [[usize; 2]; 3]);
    // keyed by horizon, h and δ in µs (exact for the values a study file gives)
    let mut by: BTreeMap<(u64, u64, u64), Row> = BTreeMap::new();
    for r in st.settings.iter().filter(|r| r.episodes > 0) {
        let us = |x: f64| (x * 1e6).round() as u64;
        let e = by
            .entry((
                us(r.setting.horizon),
                us(r.setting.pred_step),
                us(r.setting.dt.unwrap_or(base_dt)),
            ))
            .or_insert((r.horizon_steps, 0, [[0; 2]; 3]));
        e.1 += 1;
        for k in 0..3 {
            e.2[k][0] += r.stabilised[k][0];
            e.2[k][1] += r.stabilised[k][1];
        }
    }
    let _ = writeln!(
        s,
        "\n### Does anything stabilise? Per horizon, prediction step h and control period δ\n\nStabilised episodes (within 0.05 m and 0.1 rad for the last 2 s and more) over every run setting there.\n\n| horizon [s] | h [s] | δ [s] | N | settings | MPC | RQL | SQL | any stabilises |\n|---|---|---|---|---|---|---|---|---|"
    );
    for ((h, p, d), (n, settings, won)) in &by {
        let sec = |x: u64| fmt_num(x as f64 / 1e6);
        let cell = |w: [usize; 2]| format!("{}/{}", w[0], w[1]);
        let any = won.iter().any(|w| w[0] > 0);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {n} | {settings} | {} | {} | {} | {} |",
            sec(*h),
            sec(*p),
            sec(*d),
            cell(won[0]),
            cell(won[1]),
            cell(won[2]),
            if any { "yes" } else { "no" }
        );
    }
}

/// The heading and the paragraph on the design, the settings' statuses, the runs and the time.
fn summary(s: &mut String, st: &Study) {
    let c = &st.config;
    let count =
        |f: &dyn Fn(&SettingStatus) -> bool| st.settings.iter().filter(|r| f(&r.status)).count();
    let tested = count(&|x| matches!(x, SettingStatus::Tested));
    let degenerate = count(&|x| matches!(x, SettingStatus::Degenerate { .. }));
    let unreliable = count(&|x| matches!(x, SettingStatus::Unreliable { .. }));
    let _ = writeln!(
        s,
        "## The paper's claims across the settings it leaves open\n\n{} design, {} settings: {tested} tested, {degenerate} degenerate (not run), {unreliable} unreliable (below {:.0} % verified solves); backend {}, {} runs per start from {} starts{}. Wall time {:.0} s ({} episodes computed, {} reused from earlier episode files).\n",
        match c.design {
            Design::OneAtATime => "One-at-a-time",
            Design::Full => "Full",
        },
        st.settings.len(),
        100.0 * c.thresholds.min_verified,
        c.backend,
        c.runs,
        st.starts.len(),
        c.starts_note
            .as_ref()
            .map_or(String::new(), |n| format!(" ({})", crate::escape::markdown(n))),
        st.wall_s,
        st.counts.computed,
        st.counts.reused
    );
}

/// The pre-registered primary analysis: its setting with the sources, its table, the claims
/// it does not test.
fn primary_section(s: &mut String, st: &Study) {
    let Some(p) = &st.primary else {
        return;
    };
    let c = &p.config;
    let _ = writeln!(
        s,
        "### Primary analysis (pre-registered: experiments/claims.toml)\n\nOne test per claim of the paper's results section, fixed before the runs, at the settings {} and {}; α = {}, family: {}; {} bootstrap resamples (at least {}).\n",
        p.settings[0], p.settings[1], c.alpha, c.family, p.bootstrap_used, c.bootstrap
    );
    if let Some(why) = &p.not_made {
        let _ = writeln!(s, "**Not made:** {why}.\n");
    } else {
        primary_rows(s, &p.rows);
        let testable = p
            .rows
            .iter()
            .filter(|r| r.row.verdict != crate::claims::Verdict::NotTestable)
            .count();
        let _ = writeln!(
            s,
            "\n{testable} of {} primary tests testable; \"Holm\" is corrected across them.",
            p.rows.len()
        );
    }
    baselines_table(s, p);
    search_table(s, p);
    variants_tables(s, p);
    for u in &c.untested {
        let _ = writeln!(s, "\nNot tested: {u}.");
    }
    let _ = writeln!(s, "\nWhere the primary setting's values come from:\n");
    for (k, v) in &c.sources {
        let _ = writeln!(s, "- `{k}`: {v}");
    }
    let _ = writeln!(s);
}

/// A table of primary tests: the claim in front of each test's row.
fn primary_rows(s: &mut String, rows: &[PrimaryRow]) {
    let header = crate::claims::ROW_HEADER.replacen("|---|", "|---|---|", 1);
    let _ = writeln!(s, "| claim {header}");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} {}",
            r.claim,
            crate::claims::row_line(&r.row, &|l| l.to_string())
        );
    }
}

/// The critic search: every candidate as scored on its own episodes, the chosen one marked.
fn search_table(s: &mut String, p: &Primary) {
    let Some(sel) = &p.critic_selection else {
        return;
    };
    let x = p.config.critic_search.as_ref();
    let _ = writeln!(
        s,
        "\n#### The critic search (before the primary tests, on episodes of its own)\n\nRQL and SQL at both primary horizons from {} starts of the search's own, {} runs each, seeds from {}. Rule: {}.\n\n| critic | score: mean corr(Q̂, return) | RQL | SQL | stabilised at {} s: RQL | SQL | median final distance at {} s [m]: RQL | SQL | verified |\n|---|---|---|---|---|---|---|---|---|",
        x.map_or(0, |x| x.starts.len()),
        x.map_or(0, |x| x.runs),
        x.map_or(0, |x| x.seed),
        sel.rule,
        p.config.setting.horizons[1],
        p.config.setting.horizons[1],
    );
    for (i, c) in sel.scored.iter().enumerate() {
        let mark = if i == sel.best { " **(chosen)**" } else { "" };
        let _ = writeln!(
            s,
            "| {}{mark} | {:.2} | {:.2} | {:.2} | {}/{} | {}/{} | {} | {} | {:.1} % |",
            c.candidate.label(),
            c.score,
            c.corr[0],
            c.corr[1],
            c.stabilised_long[0][0],
            c.stabilised_long[0][1],
            c.stabilised_long[1][0],
            c.stabilised_long[1][1],
            fmt_num(c.final_distance_long[0]),
            fmt_num(c.final_distance_long[1]),
            100.0 * c.verified_share
        );
    }
    let best = &sel.scored[sel.best];
    let _ = writeln!(
        s,
        "\n{}",
        if sel.learns {
            format!(
                "The chosen critic learns: its score {:.2} reaches the threshold {}.",
                best.score,
                crate::claims::CRITIC_CORR_MIN
            )
        } else {
            format!(
                "No candidate learns: the best score {:.2} is below the threshold {}. The claims are made again under it all the same, as the best critic found, not as one that learns.",
                best.score,
                crate::claims::CRITIC_CORR_MIN
            )
        }
    );
}

/// The primary tests made again: under the chosen critic, and in robot-like runs.
fn variants_tables(s: &mut String, p: &Primary) {
    for v in &p.variants {
        let title = match v.name.as_str() {
            "best-critic" => "The primary tests under the critic the search chose",
            "robot-runs" => "The primary tests in runs like repeated robot runs",
            _ => "The primary tests made again",
        };
        let _ = writeln!(
            s,
            "\n#### {title} (`{}`)\n\nWhat differs: {}. Settings {} and {}; the same tests, level and family (Holm across these tests); {} bootstrap resamples.\n",
            v.name, v.change, v.settings[0], v.settings[1], v.bootstrap_used
        );
        if v.name == "robot-runs" {
            if let Some(d) = &p.robot_draws {
                let sp: Vec<String> = super::super::plant::draws::PARAMETERS
                    .iter()
                    .zip(&d.shrinkage)
                    .map(|(n, r)| format!("{n} {} ± {}", fmt_num(r[0]), fmt_num(r[1])))
                    .collect();
                let _ = writeln!(
                    s,
                    "Drawn from {} of {} recordings of {} ({} with a parameter not identified and {} with an invalid actuator left out); pooled value ± spread between recordings: {}.\n",
                    d.drawable.len(),
                    d.recordings,
                    d.robot,
                    d.not_identified,
                    d.invalid,
                    sp.join(", ")
                );
            }
        }
        if let Some(why) = &v.not_made {
            let _ = writeln!(s, "**Not made:** {why}.\n");
            continue;
        }
        primary_rows(s, &v.rows);
        // beside each row: the primary table's verdict, so a changed one shows
        let changed: Vec<String> = v
            .rows
            .iter()
            .zip(&p.rows)
            .filter(|(a, b)| a.row.corrected != b.row.corrected)
            .map(|(a, b)| {
                format!(
                    "`{}` {} (primary: {})",
                    a.row.hypothesis.id(),
                    a.row.corrected.word(),
                    b.row.corrected.word()
                )
            })
            .collect();
        let _ = writeln!(
            s,
            "\nHolm verdicts that differ from the primary table: {}.",
            if changed.is_empty() {
                "none".into()
            } else {
                changed.join(", ")
            }
        );
    }
}

/// An interval as `estimate [lo, hi]`, or "–" when it has no estimate.
fn ci(m: &crate::stats::Interval) -> String {
    if m.estimate.is_finite() {
        format!(
            "{} [{}, {}]",
            fmt_num(m.estimate),
            fmt_num(m.lo),
            fmt_num(m.hi)
        )
    } else {
        "–".into()
    }
}

/// The baselines of the primary run: learning against structure.
fn baselines_table(s: &mut String, p: &Primary) {
    if p.baselines.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n#### Learning against structure: baselines in the primary run\n\nAt each primary setting: MPC with a fixed terminal cost κ·ρ (RQL's objective with its critic frozen at Q̂ = κ·ρ), and RQL and SQL with their critic frozen at the final weights of a warm-up episode (another seed from the same start). Differences are paired by start and seed (this − the other; negative: cheaper), 95 % two-level intervals over starts.\n\n| horizon [s] | run | mean cost | stabilised | − MPC | − its learner |\n|---|---|---|---|---|---|"
    );
    for r in &p.baselines {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {}/{} | {} | {} |",
            fmt_num(r.horizon_s),
            r.label,
            ci(&r.cost),
            r.stabilised[0],
            r.stabilised[1],
            if r.kind.is_none() && r.controller == crate::actor::Controller::Mpc {
                "–".into()
            } else {
                ci(&r.vs_mpc)
            },
            r.vs_learner.as_ref().map_or("–".into(), ci)
        );
    }
}

/// The claims, per start for the base setting and the settings that differ from it only in
/// the horizon.
fn claims_section(s: &mut String, st: &Study) {
    let _ = writeln!(
        s,
        "### Exploratory: the claims across every tested setting\n"
    );
    let base = &st.settings[0].setting;
    let near_base: Vec<String> = st
        .settings
        .iter()
        .filter(|r| {
            Setting {
                horizon: base.horizon,
                ..r.setting
            } == *base
        })
        .map(|r| r.id.clone())
        .collect();
    s.push_str(&crate::claims::markdown(
        &st.exploratory,
        Some(&near_base),
        &|l| l.to_string(),
    ));
}

/// The degenerate and unreliable settings, each with why ("None." when every one was tested).
fn outside_verdicts(s: &mut String, st: &Study) {
    let _ = writeln!(s, "\n### Settings outside the verdicts\n");
    let mut any = false;
    for r in &st.settings {
        match &r.status {
            SettingStatus::Tested => {}
            SettingStatus::Degenerate { reason } => {
                any = true;
                let _ = writeln!(
                    s,
                    "- `{}` ({}): degenerate, not run: {reason}",
                    r.id, r.change
                );
            }
            SettingStatus::Unreliable {
                verified,
                min_verified,
            } => {
                any = true;
                let _ = writeln!(
                    s,
                    "- `{}` ({}): unreliable: {:.1} % of its solves verified, below {:.0} %",
                    r.id,
                    r.change,
                    100.0 * verified,
                    100.0 * min_verified
                );
            }
        }
    }
    if !any {
        let _ = writeln!(s, "None.");
    }
}

/// The table of every setting's mean accumulated costs, verified share and episodes.
fn cost_table(s: &mut String, st: &Study) {
    let _ = writeln!(
        s,
        "\n### Mean accumulated cost per setting [95 % two-level interval]\n\n| setting | id | N | status | MPC | RQL | SQL | verified | episodes |\n|---|---|---|---|---|---|---|---|---|"
    );
    for r in &st.settings {
        let status = match r.status {
            SettingStatus::Tested => "tested",
            SettingStatus::Degenerate { .. } => "degenerate",
            SettingStatus::Unreliable { .. } => "unreliable",
        };
        let _ = writeln!(
            s,
            "| {} | `{}` | {} | {status} | {} | {} | {} | {} | {} |",
            r.change,
            r.id,
            r.horizon_steps,
            ci(&r.cost[0]),
            ci(&r.cost[1]),
            ci(&r.cost[2]),
            if r.verified_share.is_finite() {
                format!("{:.1} %", 100.0 * r.verified_share)
            } else {
                "–".into()
            },
            r.episodes
        );
    }
}

/// Writes `out/study.json`, `out/study.md`, `out/episodes.csv`, `out/forest.svg` and
/// `out/report.html`; returns the Markdown.
pub fn write(st: &Study, out: &Path) -> std::io::Result<String> {
    let md = markdown(st);
    let json = serde_json::to_string_pretty(st).map_err(std::io::Error::other)?;
    crate::io::write_atomic(&out.join("study.json"), json.as_bytes())?;
    crate::io::write_atomic(&out.join("study.md"), md.as_bytes())?;
    crate::io::write_atomic(&out.join("episodes.csv"), st.episodes_csv.as_bytes())?;
    let fig = out.join("forest.svg");
    let (cells, labels): (Vec<String>, Vec<String>) = st
        .settings
        .iter()
        .filter(|r| matches!(r.status, SettingStatus::Tested))
        .map(|r| (r.id.clone(), r.change.clone()))
        .unzip();
    crate::figures::claims::forest(
        &st.exploratory,
        &[
            Hypothesis::RqlBelowMpc,
            Hypothesis::SqlBelowMpc,
            Hypothesis::SqlBelowRql,
        ],
        &cells,
        &labels,
        &fig,
    )
    .map_err(std::io::Error::other)?;
    let note = crate::report::timing_note(st.environment.jobs);
    crate::report::html::write(
        out,
        &crate::report::html::Page {
            title: "mpcrl study: the paper's claims across the settings it leaves open".into(),
            markdown: &md,
            figures: vec![fig],
            environment: &st.environment,
            provenance: &st.provenance,
            timing_note: &note,
        },
    )?;
    Ok(md)
}
