//! The model of how the commands reach the motion, and its least-squares fit on a grid.
//!
//! Per velocity c ∈ {v, ω}, the realised rate is `g·y(t)` with `y' = (u(t − d) − y)/τ`: the
//! command `u` (each logged command held from its sample to the next, zero-order hold) delayed
//! by `d`, lagged by `τ` and scaled by `g`. An observation is the mean rate over an interval
//! `[a, b]` derived from the logged poses ([`super::observe`]); the model's is `g` times the
//! mean of `y` over it, exact (the integral of the lag's response to a piecewise-constant input).
//! For fixed `(d, τ)` the model is linear in `g`, so the sums `Σr²` and `Σr·z` per grid cell
//! give the best gain and the residual in closed form, and the sums of recordings add.

/// One velocity's observations of a segment: the mean rate over `[q[ia], q[ib]]`, or the rate at
/// `q[ia]` when `ia == ib` (a logged twist).
#[derive(Clone, Debug, Default)]
pub(crate) struct Channel {
    /// Query times, ascending, all within the segment.
    pub q: Vec<f64>,
    /// Observations: indices of the interval's ends in `q`, the observed mean rate, and the
    /// clustering unit it belongs to.
    pub obs: Vec<Obs>,
}

/// One observation.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Obs {
    pub ia: usize,
    pub ib: usize,
    pub z: f64,
    pub unit: usize,
    /// Whether it follows the previous observation directly (the pair enters the noise estimate).
    pub follows: bool,
}

/// A stretch of a recording free of gaps, time reversals and missing commands.
#[derive(Clone, Debug)]
pub(crate) struct Segment {
    /// Sample times.
    pub t: Vec<f64>,
    /// The command of each sample interval (one fewer than `t`), per velocity.
    pub cmd: [Vec<f64>; 2],
    /// The command taken to hold before the segment (0 when the robot starts at rest).
    pub pre: [f64; 2],
    /// The observations of v and of ω the fit uses.
    pub ch: [Channel; 2],
    /// The pose-derived observations (the noise estimate's), when the fit observes the twist.
    pub pose_ch: Option<[Channel; 2]>,
}

impl Segment {
    /// The largest command step of velocity `c` (from `pre` to the first command, and between
    /// consecutive commands).
    pub fn largest_step(&self, c: usize) -> f64 {
        let u = &self.cmd[c];
        let mut m = u.first().map_or(0.0, |u0| (u0 - self.pre[c]).abs());
        for w in u.windows(2) {
            m = m.max((w[1] - w[0]).abs());
        }
        m
    }

    /// The largest |command| of velocity `c`.
    pub fn largest_command(&self, c: usize) -> f64 {
        self.cmd[c]
            .iter()
            .chain(std::iter::once(&self.pre[c]))
            .fold(0.0, |m: f64, u| m.max(u.abs()))
    }
}

/// The grid of delays and lags.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Grid {
    pub delays: Vec<f64>,
    pub lags: Vec<f64>,
}

impl Grid {
    /// `0, step, …, max` for both.
    pub fn new(max_delay: f64, max_lag: f64, step: f64) -> Grid {
        let axis = |max: f64| {
            let n = (max / step).round() as usize;
            (0..=n).map(|i| i as f64 * step).collect::<Vec<_>>()
        };
        Grid {
            delays: axis(max_delay),
            lags: axis(max_lag),
        }
    }

    /// Cells: delay-major.
    pub fn cells(&self) -> usize {
        self.delays.len() * self.lags.len()
    }

    /// The (delay, lag) of a cell.
    pub fn at(&self, cell: usize) -> (f64, f64) {
        let nl = self.lags.len();
        (self.delays[cell / nl], self.lags[cell % nl])
    }
}

/// Adds the lag's response to `w` held for `s` seconds to the integral `acc` and the state `y`.
#[inline]
fn hold(acc: &mut f64, y: &mut f64, w: f64, s: f64, tau: f64) {
    if s <= 0.0 {
        return;
    }
    if tau > 0.0 {
        let e = (-s / tau).exp();
        *acc += w * s + (*y - w) * tau * (1.0 - e);
        *y = w + (*y - w) * e;
    } else {
        *acc += w * s;
        *y = w;
    }
}

/// The integral of the unit-gain response `y` from the segment's start to each query time of
/// `ch`, and `y` there, for velocity `c` under delay `d` and lag `tau`, into `out`.
pub(crate) fn integrals(
    seg: &Segment,
    ch: &Channel,
    c: usize,
    (d, tau): (f64, f64),
    out: &mut Vec<[f64; 2]>,
) {
    let (t, u, q) = (&seg.t, &seg.cmd[c], &ch.q);
    out.clear();
    let (mut now, mut y, mut acc, mut w) = (t[0], seg.pre[c], 0.0, seg.pre[c]);
    let mut j = 0;
    for &qt in q {
        // a command takes effect just after its time: a point query there sees the one before
        while j < u.len() && t[j] + d < qt {
            let tb = t[j] + d;
            hold(&mut acc, &mut y, w, tb - now, tau);
            now = now.max(tb);
            w = u[j];
            j += 1;
        }
        hold(&mut acc, &mut y, w, qt - now, tau);
        now = now.max(qt);
        out.push([acc, y]);
    }
}

/// The unit-gain response at each observation of `ch` (velocity `c`): its mean over the
/// interval, or its value at a point observation, into `r`.
pub(crate) fn responses(
    seg: &Segment,
    ch: &Channel,
    c: usize,
    d_tau: (f64, f64),
    scratch: &mut Vec<[f64; 2]>,
    r: &mut Vec<f64>,
) {
    integrals(seg, ch, c, d_tau, scratch);
    let q = &ch.q;
    r.clear();
    r.extend(ch.obs.iter().map(|o| {
        if o.ia == o.ib {
            scratch[o.ia][1]
        } else {
            (scratch[o.ib][0] - scratch[o.ia][0]) / (q[o.ib] - q[o.ia])
        }
    }));
}

/// One velocity's sums over a set of observations: per cell `Σr²` and `Σr·z`, and `Σz²`, n.
#[derive(Clone, Debug)]
pub(crate) struct Sums {
    pub rr: Vec<f64>,
    pub rz: Vec<f64>,
    pub zz: f64,
    pub n: usize,
}

impl Sums {
    /// Zero sums over `cells` cells.
    pub fn new(cells: usize) -> Sums {
        Sums {
            rr: vec![0.0; cells],
            rz: vec![0.0; cells],
            zz: 0.0,
            n: 0,
        }
    }

    /// Adds `w` times `o`.
    pub fn add(&mut self, o: &Sums, w: f64) {
        for (a, b) in self.rr.iter_mut().zip(&o.rr) {
            *a += w * b;
        }
        for (a, b) in self.rz.iter_mut().zip(&o.rz) {
            *a += w * b;
        }
        self.zz += w * o.zz;
        self.n += (w * o.n as f64).round() as usize;
    }

    /// The best gain and the residual sum of squares at `cell` (None: no response there).
    pub fn at(&self, cell: usize) -> Option<(f64, f64)> {
        let rr = self.rr[cell];
        (rr > 0.0).then(|| {
            let g = self.rz[cell] / rr;
            (g, (self.zz - self.rz[cell] * g).max(0.0))
        })
    }

    /// The cell of least residual among `cells` (ties: the first), with its gain and residual.
    pub fn best(&self, cells: impl Iterator<Item = usize>) -> Option<(usize, f64, f64)> {
        let mut out: Option<(usize, f64, f64)> = None;
        for c in cells {
            if let Some((g, sse)) = self.at(c) {
                if out.is_none_or(|o| sse < o.2) {
                    out = Some((c, g, sse));
                }
            }
        }
        out
    }
}

/// The sums of every unit of one recording's segments, per velocity: `out[unit][c]`.
pub(crate) fn grid_sums(segs: &[Segment], units: usize, grid: &Grid) -> Vec<[Sums; 2]> {
    let cells = grid.cells();
    let mut out: Vec<[Sums; 2]> = (0..units)
        .map(|_| [Sums::new(cells), Sums::new(cells)])
        .collect();
    let (mut scratch, mut r) = (Vec::new(), Vec::new());
    for seg in segs {
        for c in 0..2 {
            for o in &seg.ch[c].obs {
                let s = &mut out[o.unit][c];
                s.zz += o.z * o.z;
                s.n += 1;
            }
            if seg.ch[c].obs.is_empty() {
                continue;
            }
            for cell in 0..cells {
                responses(seg, &seg.ch[c], c, grid.at(cell), &mut scratch, &mut r);
                for (o, ri) in seg.ch[c].obs.iter().zip(&r) {
                    let s = &mut out[o.unit][c];
                    s.rr[cell] += ri * ri;
                    s.rz[cell] += ri * o.z;
                }
            }
        }
    }
    out
}

/// Residual pairs of velocity `c`'s pose-derived observations at `(d, tau, g)`: per unit, `Σ eₖ·eₖ₊₁·Δtₖ·Δtₖ₊₁` over
/// observations that follow one another, and their count. For white pose noise of standard
/// deviation σ the derived rates' consecutive errors have covariance −σ²/(Δtₖ·Δtₖ₊₁), so minus
/// the mean is σ²; smooth model error adds a positive part, so the estimate errs low.
pub(crate) fn residual_pairs(
    segs: &[Segment],
    units: usize,
    c: usize,
    (d, tau, g): (f64, f64, f64),
) -> Vec<(f64, usize)> {
    let mut out = vec![(0.0, 0); units];
    let (mut scratch, mut r) = (Vec::new(), Vec::new());
    for seg in segs {
        let ch = seg.pose_ch.as_ref().map_or(&seg.ch[c], |p| &p[c]);
        if ch.obs.is_empty() {
            continue;
        }
        responses(seg, ch, c, (d, tau), &mut scratch, &mut r);
        for k in 1..ch.obs.len() {
            let (a, b) = (ch.obs[k - 1], ch.obs[k]);
            if !b.follows {
                continue;
            }
            let ea = a.z - g * r[k - 1];
            let eb = b.z - g * r[k];
            let (da, db) = (ch.q[a.ib] - ch.q[a.ia], ch.q[b.ib] - ch.q[b.ia]);
            let u = &mut out[b.unit];
            u.0 += ea * eb * da * db;
            u.1 += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(t: Vec<f64>, u: Vec<f64>, pre: f64) -> Segment {
        let q = t.clone();
        let obs = (0..t.len() - 1)
            .map(|k| Obs {
                ia: k,
                ib: k + 1,
                z: 0.0,
                unit: 0,
                follows: k > 0,
            })
            .collect();
        Segment {
            pose_ch: None,
            cmd: [u.clone(), u],
            pre: [pre, pre],
            ch: [
                Channel {
                    q: q.clone(),
                    obs: Vec::clone(&obs),
                },
                Channel { q, obs },
            ],
            t,
        }
    }

    #[test]
    fn the_response_integral_by_hand() {
        // a step from rest to 1 at t = 0, delayed by 0.05, lagged by 0.1: over [0, 0.2]
        let s = seg(vec![0.0, 0.1, 0.2], vec![1.0, 1.0], 0.0);
        let mut out = Vec::new();
        integrals(&s, &s.ch[0], 0, (0.05, 0.1), &mut out);
        let int = |t: f64| {
            let s = t - 0.05;
            if s <= 0.0 {
                0.0
            } else {
                s - 0.1 * (1.0 - (-s / 0.1f64).exp())
            }
        };
        for (k, t) in [0.0, 0.1, 0.2].into_iter().enumerate() {
            assert!(
                (out[k][0] - int(t)).abs() < 1e-15,
                "{k}: {:?} vs {}",
                out[k],
                int(t)
            );
        }
        // no lag, no delay: the held commands themselves
        let s = seg(vec![0.0, 0.1, 0.3], vec![2.0, -1.0], 5.0);
        integrals(&s, &s.ch[1], 1, (0.0, 0.0), &mut out);
        let want = [[0.0, 5.0], [0.2, 2.0], [0.0, -1.0]];
        assert_eq!(out.len(), want.len());
        for (o, w) in out.iter().zip(want) {
            // the interval's length 0.3 − 0.1 − 0.2 leaves round-off
            assert!((o[0] - w[0]).abs() < 1e-15 && o[1] == w[1], "{out:?}");
        }
        // a delay longer than the segment: the command before it holds throughout
        integrals(&s, &s.ch[0], 0, (1.0, 0.0), &mut out);
        assert!((out[2][0] - 1.5).abs() < 1e-15);
    }

    #[test]
    fn the_best_gain_is_least_squares() {
        let mut s = Sums::new(1);
        // z = 2 r exactly
        for r in [1.0, 2.0, 3.0] {
            s.rr[0] += r * r;
            s.rz[0] += r * 2.0 * r;
            s.zz += 4.0 * r * r;
        }
        let (g, sse) = s.at(0).unwrap();
        assert!((g - 2.0).abs() < 1e-15 && sse.abs() < 1e-12);
        assert!(Sums::new(1).at(0).is_none());
        let grid = Grid::new(0.1, 0.2, 0.05);
        assert_eq!((grid.delays.len(), grid.lags.len()), (3, 5));
        assert_eq!(grid.at(7), (0.05, 0.1));
    }
}
