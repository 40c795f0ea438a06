//! The groups of an identification (each robot, robot × controller, each recording), their
//! fits, and the result.

use super::{fit, group, IdentifyOptions, Loaded, MODEL, OBSERVATIONS, START_RULE, STEP_MIN};
use crate::results::identify::{Identification, Row};
use crate::results::GroupKind;

/// A group to fit: its kind, name, robot, controller and members.
type Group = (GroupKind, String, String, Option<String>, Vec<usize>);

/// The rows of every group.
pub(super) fn assemble(
    loaded: Vec<Loaded>,
    not_used: Vec<(String, String)>,
    grid: &fit::Grid,
    opts: &IdentifyOptions,
) -> Identification {
    let mut rows = Vec::new();
    let mut steps = Vec::new();
    for (kind, name, robot, controller, members) in groups_of(&loaded) {
        let resamples = if kind == GroupKind::Recording {
            0
        } else {
            opts.resamples
        };
        let o = IdentifyOptions {
            resamples,
            ..opts.clone()
        };
        let Some(g) = group::fit_group(&loaded, &members, grid, &o) else {
            continue;
        };
        if kind == GroupKind::Robot {
            steps.push(super::steps::step_curve(&loaded, &members, &name, &g.point));
        }
        let (heading, observed) = sources_of(&loaded, &members);
        let [delay, lag_v, lag_w, gain_v, gain_w, np, nh] = g.estimates;
        rows.push(Row {
            group_kind: kind,
            group: name,
            robot,
            controller,
            recordings: members.len(),
            clusters: if resamples > 0 { g.clusters } else { 0 },
            observations: g.observations,
            heading: heading.into(),
            observed: observed.into(),
            delay_s: delay,
            lag_v_s: lag_v,
            lag_omega_s: lag_w,
            gain_v,
            gain_omega: gain_w,
            noise_position_m: np,
            noise_heading_rad: nh,
            delay_omega_alone_s: g.point.delay_omega,
            rms: g.rms,
            rms_default: g.rms_default,
        });
    }
    Identification {
        model: MODEL,
        observations: OBSERVATIONS,
        start_rule: START_RULE,
        grid_s: [opts.max_delay_s, opts.max_lag_s, opts.step_s],
        step_min: STEP_MIN,
        gap_s: opts.gap_s,
        resamples: opts.resamples,
        seed: opts.seed,
        block_s: opts.block_s,
        span_s: opts.span_s,
        recordings: loaded.into_iter().map(|l| l.info).collect(),
        not_used,
        rows,
        steps,
    }
}

/// The groups fitted: each robot, each robot × controller, then each recording, as (kind, name,
/// robot, controller, members).
fn groups_of(loaded: &[Loaded]) -> Vec<Group> {
    let mut robots: Vec<String> = loaded.iter().map(|l| l.info.robot.clone()).collect();
    robots.sort();
    robots.dedup();
    let mut groups: Vec<Group> = Vec::new();
    for r in &robots {
        let members: Vec<usize> = (0..loaded.len())
            .filter(|&i| loaded[i].info.robot == *r)
            .collect();
        groups.push((
            GroupKind::Robot,
            r.clone(),
            r.clone(),
            None,
            members.clone(),
        ));
        let mut ctrls: Vec<String> = members
            .iter()
            .filter_map(|&i| loaded[i].info.controller.clone())
            .collect();
        ctrls.sort();
        ctrls.dedup();
        for c in ctrls {
            let m: Vec<usize> = members
                .iter()
                .copied()
                .filter(|&i| loaded[i].info.controller.as_deref() == Some(c.as_str()))
                .collect();
            groups.push((
                GroupKind::Controller,
                format!("{r} / {c}"),
                r.clone(),
                Some(c),
                m,
            ));
        }
    }
    for (i, l) in loaded.iter().enumerate() {
        groups.push((
            GroupKind::Recording,
            l.info.source.clone(),
            l.info.robot.clone(),
            l.info.controller.clone(),
            vec![i],
        ));
    }
    groups
}

/// Where a group's ω came from (`logged`, `derived`, or both) and what it observes (`twist`,
/// `poses`, or both).
fn sources_of(loaded: &[Loaded], members: &[usize]) -> (&'static str, &'static str) {
    let logged = members
        .iter()
        .filter(|&&i| loaded[i].heading_logged)
        .count();
    let heading = match (logged, members.len() - logged) {
        (_, 0) => "logged",
        (0, _) => "derived",
        _ => "derived+logged",
    };
    let twists = members
        .iter()
        .filter(|&&i| loaded[i].info.observed == "twist")
        .count();
    let observed = match (twists, members.len() - twists) {
        (_, 0) => "twist",
        (0, _) => "poses",
        _ => "poses+twist",
    };
    (heading, observed)
}
