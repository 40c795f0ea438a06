//! The start step drawn in identify.svg ([`crate::figures::identify`]), one curve set per robot.
//! Over the first [`SPAN_S`] of every
//! segment that starts at rest, the mean observed speed of its first, second, … observation
//! (at their mean time), beside the mean speed the identified actuator predicts there under the
//! same commands and the default model plant's (no delay, lag 0.05 s, unit gain).

use super::fit::responses;
use super::group::Point;
use super::{Loaded, DEFAULT_PLANT_LAG_S};
use crate::results::identify::{StepCurve, SPAN_S};

/// The most observations of a start the figure shows.
const MAX_BINS: usize = 400;

/// The curves of the robot group `members`, at its fit `p`.
pub(crate) fn step_curve(
    loaded: &[Loaded],
    members: &[usize],
    robot: &str,
    p: &Point,
) -> StepCurve {
    // per observation index: Σ observed, Σ fitted, Σ default, count, Σ time
    let mut acc = vec![[0.0; 5]; MAX_BINS];
    let mut starts = 0;
    let (mut scratch, mut fitted, mut default) = (Vec::new(), Vec::new(), Vec::new());
    for &m in members {
        for seg in loaded[m]
            .prepared
            .segments
            .iter()
            .filter(|s| s.pre == [0.0, 0.0])
        {
            starts += 1;
            let ch = &seg.ch[0];
            responses(seg, ch, 0, (p.delay, p.lag[0]), &mut scratch, &mut fitted);
            responses(
                seg,
                ch,
                0,
                (0.0, DEFAULT_PLANT_LAG_S),
                &mut scratch,
                &mut default,
            );
            for (k, o) in ch.obs.iter().enumerate() {
                let mid = 0.5 * (ch.q[o.ia] + ch.q[o.ib]) - seg.t[0];
                if mid > SPAN_S || k >= MAX_BINS {
                    break;
                }
                let a = &mut acc[k];
                a[0] += o.z;
                a[1] += p.gain[0] * fitted[k];
                a[2] += default[k];
                a[3] += 1.0;
                a[4] += mid;
            }
        }
    }
    let mut c = StepCurve {
        robot: robot.to_string(),
        starts,
        t: Vec::new(),
        curves: Default::default(),
    };
    for a in acc.iter().filter(|a| a[3] > 0.0) {
        c.t.push(a[4] / a[3]);
        for j in 0..3 {
            c.curves[j].push(a[j] / a[3]);
        }
    }
    c
}
