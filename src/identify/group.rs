//! The fit of a group of recordings: the point estimate over all their observations, a
//! bootstrap over clusters (recordings, or blocks of time for a group of one), the pose noise
//! at the estimate, and whether each parameter is identified.

use super::fit::{residual_pairs, Grid, Sums};
use super::{IdentifyOptions, Loaded, STEP_MIN};
use crate::results::identify::Estimate;

/// The point fit of summed observations.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Point {
    pub delay: f64,
    pub lag: [f64; 2],
    pub gain: [f64; 2],
    pub sse: [f64; 2],
    /// The delay the ω observations alone prefer (NaN: none).
    pub delay_omega: f64,
}

/// The fit of the sums of v (`sv`) and ω (`sw`): the delay and v's lag of least v residual,
/// ω's lag at that delay.
pub(crate) fn point(sv: &Sums, sw: &Sums, grid: &Grid) -> Option<Point> {
    let cells = grid.cells();
    let nl = grid.lags.len();
    let (cv, gv, ev) = sv.best(0..cells)?;
    let (d, tv) = grid.at(cv);
    let di = cv / nl;
    let (tw, gw, ew) = match sw.best(di * nl..(di + 1) * nl) {
        Some((cw, gw, ew)) => (grid.at(cw).1, gw, ew),
        None => (f64::NAN, f64::NAN, f64::NAN),
    };
    Some(Point {
        delay: d,
        lag: [tv, tw],
        gain: [gv, gw],
        sse: [ev, ew],
        delay_omega: sw.best(0..cells).map_or(f64::NAN, |(c, _, _)| grid.at(c).0),
    })
}

/// A cluster of the bootstrap: units of recordings, `(recording, unit)`.
pub(crate) type Cluster = Vec<(usize, usize)>;

/// The columns of a cluster's row: v's rr and rz per cell, zz, n; the same for ω; the noise
/// pairs' sums and counts of v and of ω. `noise(r, u)` gives a unit's pairs.
fn row(
    recs: &[Loaded],
    cl: &Cluster,
    noise: &dyn Fn(usize, usize) -> [(f64, usize); 2],
    cells: usize,
) -> Vec<f64> {
    let mut r = vec![0.0; 4 * cells + 8];
    for &(rec, unit) in cl {
        let mut o = 0;
        for c in 0..2 {
            let s = &recs[rec].sums[unit][c];
            for (a, b) in r[o..o + cells].iter_mut().zip(&s.rr) {
                *a += b;
            }
            for (a, b) in r[o + cells..o + 2 * cells].iter_mut().zip(&s.rz) {
                *a += b;
            }
            r[o + 2 * cells] += s.zz;
            r[o + 2 * cells + 1] += s.n as f64;
            o += 2 * cells + 2;
        }
        for (i, n) in noise(rec, unit).iter().enumerate() {
            r[o + 2 * i] += n.0;
            r[o + 2 * i + 1] += n.1 as f64;
        }
    }
    r
}

/// Sums of v and ω from a weighted row.
fn sums_of(row: &[f64], cells: usize) -> (Sums, Sums, [(f64, f64); 2]) {
    let block = 2 * cells + 2;
    let one = |o: usize| Sums {
        rr: row[o..o + cells].to_vec(),
        rz: row[o + cells..o + 2 * cells].to_vec(),
        zz: row[o + 2 * cells],
        n: row[o + 2 * cells + 1].round() as usize,
    };
    let n = 2 * block;
    (
        one(0),
        one(block),
        [(row[n], row[n + 1]), (row[n + 2], row[n + 3])],
    )
}

/// σ from noise pairs (NaN when the pairs do not show noise).
pub(crate) fn sigma((sum, count): (f64, f64)) -> f64 {
    if count > 0.0 && -sum / count > 0.0 {
        (-sum / count).sqrt()
    } else {
        f64::NAN
    }
}

/// What a group's fit found.
#[derive(Clone, Debug)]
pub(crate) struct GroupResult {
    pub point: Point,
    pub clusters: usize,
    /// delay, lag v, lag ω, gain v, gain ω, σ position, σ heading.
    pub estimates: [Estimate; 7],
    /// Residual RMS of v and ω at the fit, and at the default model plant.
    pub rms: [f64; 2],
    pub rms_default: [f64; 2],
    pub observations: [usize; 2],
}

/// The cell of the grid nearest `(d, tau)`.
fn nearest(grid: &Grid, d: f64, tau: f64) -> usize {
    let near = |v: &[f64], x: f64| {
        v.iter()
            .enumerate()
            .min_by(|a, b| (a.1 - x).abs().total_cmp(&(b.1 - x).abs()))
            .map_or(0, |(i, _)| i)
    };
    near(&grid.delays, d) * grid.lags.len() + near(&grid.lags, tau)
}

/// The sums of v and ω over every unit of every member.
fn pooled_sums(recs: &[Loaded], members: &[usize], cells: usize) -> (Sums, Sums) {
    let (mut sv, mut sw) = (Sums::new(cells), Sums::new(cells));
    for &r in members {
        for s in &recs[r].sums {
            sv.add(&s[0], 1.0);
            sw.add(&s[1], 1.0);
        }
    }
    (sv, sw)
}

/// The noise pairs' sums and counts of v and of ω over every unit.
fn noise_total(noise: &[Vec<[(f64, usize); 2]>]) -> [(f64, f64); 2] {
    let mut total = [(0.0, 0.0); 2];
    for n in noise.iter().flatten() {
        for (t, x) in total.iter_mut().zip(n) {
            t.0 += x.0;
            t.1 += x.1 as f64;
        }
    }
    total
}

/// The bootstrap: clusters drawn with replacement, the fit redone on each resample; per
/// estimate, its values over the resamples (none with fewer than two clusters).
fn bootstrap(
    recs: &[Loaded],
    clusters: &[Cluster],
    noise_of: &dyn Fn(usize, usize) -> [(f64, usize); 2],
    grid: &Grid,
    opts: &IdentifyOptions,
) -> [Vec<f64>; 7] {
    let cells = grid.cells();
    let mut samples: [Vec<f64>; 7] = Default::default();
    if clusters.len() >= 2 && opts.resamples > 0 {
        let rows: Vec<Vec<f64>> = clusters
            .iter()
            .map(|cl| row(recs, cl, noise_of, cells))
            .collect();
        crate::stats::resampled_sums(&rows, opts.resamples, opts.seed, |r| {
            let (bv, bw, nz) = sums_of(r, cells);
            if let Some(q) = point(&bv, &bw, grid) {
                for (s, v) in samples.iter_mut().zip(values_of(&q, nz)) {
                    s.push(v);
                }
            }
        });
    }
    samples
}

/// The estimates at `values` with the bootstrap's percentile intervals over `samples`, each
/// identified until found otherwise.
fn estimates_of(values: &[f64; 7], samples: &mut [Vec<f64>; 7]) -> [Estimate; 7] {
    let mut estimates: [Estimate; 7] = Default::default();
    for (i, e) in estimates.iter_mut().enumerate() {
        let (lo, hi) = crate::stats::percentile_interval(&mut samples[i], 0.05);
        *e = Estimate {
            value: values[i],
            lo,
            hi,
            identified: true,
            note: String::new(),
        };
    }
    estimates
}

/// Fits the group of `members` (indices into `recs`).
pub(crate) fn fit_group(
    recs: &[Loaded],
    members: &[usize],
    grid: &Grid,
    opts: &IdentifyOptions,
) -> Option<GroupResult> {
    let (sv, sw) = pooled_sums(recs, members, grid.cells());
    let clusters = clusters_of(recs, members);
    let p = point(&sv, &sw, grid)?;
    let noise = noise_pairs(recs, members, &p);
    let noise_of = |r: usize, u: usize| {
        let i = members.iter().position(|&m| m == r).unwrap_or(0);
        noise[i][u]
    };
    let values = values_of(&p, noise_total(&noise));
    let mut samples = bootstrap(recs, &clusters, &noise_of, grid, opts);
    let mut estimates = estimates_of(&values, &mut samples);
    not_identified(&mut estimates, recs, members, grid);
    if clusters.len() < 2 {
        for e in &mut estimates {
            if e.note.is_empty() {
                e.note = "one cluster: no interval".into();
            }
        }
    }
    let def = nearest(grid, 0.0, super::DEFAULT_PLANT_LAG_S);
    let rms_at = |s: &Sums, cell: usize, g: f64| {
        if s.n == 0 {
            return f64::NAN;
        }
        let sse = s.zz - 2.0 * g * s.rz[cell] + g * g * s.rr[cell];
        (sse.max(0.0) / s.n as f64).sqrt()
    };
    let rms = [
        (p.sse[0] / sv.n.max(1) as f64).sqrt(),
        if sw.n > 0 {
            (p.sse[1] / sw.n as f64).sqrt()
        } else {
            f64::NAN
        },
    ];
    Some(GroupResult {
        point: p,
        clusters: clusters.len(),
        estimates,
        rms,
        rms_default: [rms_at(&sv, def, 1.0), rms_at(&sw, def, 1.0)],
        observations: [sv.n, sw.n],
    })
}

/// The bootstrap's clusters: the recordings, or the units (blocks of time) of a group of one.
fn clusters_of(recs: &[Loaded], members: &[usize]) -> Vec<Cluster> {
    if members.len() >= 2 {
        members
            .iter()
            .map(|&r| (0..recs[r].sums.len()).map(|u| (r, u)).collect())
            .collect()
    } else {
        members
            .iter()
            .flat_map(|&r| (0..recs[r].sums.len()).map(move |u| vec![(r, u)]))
            .collect()
    }
}

/// The noise pairs of every unit of every member at the point `p` (heading: logged yaw only).
fn noise_pairs(recs: &[Loaded], members: &[usize], p: &Point) -> Vec<Vec<[(f64, usize); 2]>> {
    members
        .iter()
        .map(|&r| {
            let rec = &recs[r];
            let units = rec.sums.len();
            let pv = residual_pairs(
                &rec.prepared.segments,
                units,
                0,
                (p.delay, p.lag[0], p.gain[0]),
            );
            let pw = if rec.heading_logged && p.lag[1].is_finite() {
                residual_pairs(
                    &rec.prepared.segments,
                    units,
                    1,
                    (p.delay, p.lag[1], p.gain[1]),
                )
            } else {
                vec![(0.0, 0); units]
            };
            pv.into_iter().zip(pw).map(|(a, b)| [a, b]).collect()
        })
        .collect()
}

/// The seven estimates of a fit: delay, lag v, lag ω, gain v, gain ω, σ position, σ heading.
fn values_of(p: &Point, noise: [(f64, f64); 2]) -> [f64; 7] {
    [
        p.delay,
        p.lag[0],
        p.lag[1],
        p.gain[0],
        p.gain[1],
        sigma(noise[0]),
        sigma(noise[1]),
    ]
}

/// Marks what the group's data cannot identify, with the reason: commands that never step
/// (delay, lags) or are never given (gains), a fit at the grid's edge, residuals without the
/// signature of pose noise, no logged yaw.
fn not_identified(estimates: &mut [Estimate; 7], recs: &[Loaded], members: &[usize], grid: &Grid) {
    let segments = || {
        members
            .iter()
            .flat_map(|&r| recs[r].prepared.segments.iter())
    };
    let excitation = [0, 1].map(|c| segments().fold(0.0, |m: f64, s| m.max(s.largest_step(c))));
    let commanded = [0, 1].map(|c| segments().fold(0.0, |m: f64, s| m.max(s.largest_command(c))));
    let heading_logged = members.iter().any(|&r| recs[r].heading_logged);
    let names = ["v", "omega"];
    let bound = |e: &mut Estimate, max: f64, what: &str| {
        let top = max - 1e-9;
        if e.value >= top || e.hi >= top {
            e.not(format!(
                "the fit reaches the grid's largest {what} ({max} s): the data ask for more or \
                 do not tell"
            ));
        }
    };
    // delay: from v
    if excitation[0] < STEP_MIN[0] {
        estimates[0].not(format!(
            "the commands of v never step by {} m/s or more: nothing to time",
            STEP_MIN[0]
        ));
    }
    bound(
        &mut estimates[0],
        grid.delays[grid.delays.len() - 1],
        "delay",
    );
    for c in 0..2 {
        let lag = &mut estimates[1 + c];
        if excitation[c] < STEP_MIN[c] {
            lag.not(format!(
                "the commands of {} never step by {} or more: no response to read a lag from",
                names[c], STEP_MIN[c]
            ));
        }
        if !lag.value.is_finite() {
            lag.not(format!("no observation of {}", names[c]));
        }
        bound(lag, grid.lags[grid.lags.len() - 1], "lag");
        let g = &mut estimates[3 + c];
        if commanded[c] <= 0.0 {
            g.not(format!("{} is never commanded", names[c]));
        } else if !g.value.is_finite() {
            g.not(format!("no observation of {}", names[c]));
        }
    }
    if !estimates[5].value.is_finite() {
        estimates[5].not(
            "consecutive residuals of v are not anti-correlated as pose noise makes them (model \
             error or smoothing in the log dominates)"
                .into(),
        );
    }
    if !heading_logged {
        estimates[6].not(
            "the recordings log no yaw (the chords' directions are not the pose's heading)".into(),
        );
    } else if !estimates[6].value.is_finite() {
        estimates[6].not(
            "consecutive residuals of omega are not anti-correlated as heading noise makes them"
                .into(),
        );
    }
}
