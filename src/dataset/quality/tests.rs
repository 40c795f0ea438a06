//! By-hand tests of the findings and the cleaning: faults placed at known samples and exactly
//! at their thresholds.

use super::*;

fn trajectory(rows: &[(f64, f64, f64, f64)], twist_w: Option<Vec<f64>>) -> Trajectory {
    Trajectory {
        source: "hand".into(),
        t: rows.iter().map(|r| r.0).collect(),
        x: rows.iter().map(|r| r.1).collect(),
        y: rows.iter().map(|r| r.2).collect(),
        yaw: rows.iter().map(|r| r.3).collect(),
        twist: twist_w.map(|w| w.iter().map(|&w| [0.1, w]).collect()),
        cmd: None,
        heading_derived: false,
        twist_all_zero: false,
    }
}

/// One fault of each kind at a known sample (default limits: 1 m/s, 3 rad/s, gaps over
/// 0.5 s; reach over a step of 0.1 s is 0.15 m): a spike out and back at 3, a step that
/// stays at 6, a gap before 8, a repeated time at 9, a heading jump at 10 and a logged turn
/// rate of 3.5 rad/s at 11.
fn faulty() -> Trajectory {
    let rows = [
        (0.0, 0.00, 0.0, 0.0),
        (0.1, 0.01, 0.0, 0.0),
        (0.2, 0.02, 0.0, 0.0),
        (0.3, 2.00, 0.0, 0.0),
        (0.4, 0.03, 0.0, 0.0),
        (0.5, 0.04, 0.0, 0.0),
        (0.6, 1.04, 0.0, 0.0),
        (0.7, 1.05, 0.0, 0.0),
        (1.5, 1.06, 0.0, 0.0),
        (1.5, 1.07, 0.0, 0.0),
        (1.6, 1.08, 0.0, 1.0),
        (1.7, 1.09, 0.0, 1.0),
    ];
    let mut w = vec![0.0; 12];
    w[11] = 3.5;
    trajectory(&rows, Some(w))
}

#[test]
fn each_fault_is_found_where_it_is() {
    let f = findings(&faulty(), &QualityLimits::default());
    let kinds: Vec<FindingKind> = f.iter().map(|f| f.kind).collect();
    use FindingKind::*;
    assert_eq!(
        kinds,
        [
            Outlier,
            PositionJump,
            Gap,
            NonIncreasingTime,
            HeadingJump,
            TurnRateSpike
        ]
    );
    let want = [
        (3, 0.3, 1.98),
        (6, 0.6, 10.0),
        (8, 0.7, 0.8),
        (9, 1.5, 0.0),
        (10, 1.6, 10.0),
        (11, 1.7, 3.5),
    ];
    for (f, (k, t, worst)) in f.iter().zip(want) {
        assert_eq!((f.count, &f.first_indices[..]), (1, &[k][..]), "{f:?}");
        assert_eq!(f.first_times, [t], "{f:?}");
        assert!((f.worst.unwrap() - worst).abs() < 1e-9, "{f:?}");
        assert_eq!(f.description, f.kind.describe());
    }
    // a heading derived from the path is not judged; an all-zero twist is one finding
    let mut tr = faulty();
    tr.heading_derived = true;
    tr.twist = None;
    tr.twist_all_zero = true;
    let f = findings(&tr, &QualityLimits::default());
    assert!(f
        .iter()
        .all(|f| f.kind != HeadingJump && f.kind != TurnRateSpike));
    let zero = f.iter().find(|f| f.kind == ZeroTwist).unwrap();
    assert_eq!((zero.count, zero.worst), (12, None));
}

/// Many occurrences: all counted, the first five located, the worst the largest.
#[test]
fn counts_keep_the_first_five_and_the_worst() {
    let mut tr = faulty();
    tr.twist = Some((0..12).map(|k| [0.0, 4.0 + k as f64 % 5.0]).collect());
    let f = findings(&tr, &QualityLimits::default());
    let s = f
        .iter()
        .find(|f| f.kind == FindingKind::TurnRateSpike)
        .unwrap();
    assert_eq!(s.count, 12);
    assert_eq!(s.first_indices, [0, 1, 2, 3, 4]);
    assert_eq!(s.first_times, [0.0, 0.1, 0.2, 0.3, 0.4]);
    assert_eq!(s.worst, Some(8.0));
}

/// A spike whose neighbours are apart by more than the reach but by less than a tenth of the
/// spike is still one; a first or last sample far from its only neighbour is one; a step
/// that stays is not.
#[test]
fn spikes_edges_and_steps() {
    let rows = [
        (0.0, 5.0, 0.0, 0.0),
        (0.1, 0.0, 0.0, 0.0),
        (0.2, 0.5, 0.0, 0.0),
        (0.3, 10.5, 0.0, 0.0),
        (0.4, 1.0, 0.0, 0.0),
        (0.5, 1.01, 0.0, 0.0),
        (0.6, -4.0, 0.0, 0.0),
    ];
    let tr = trajectory(&rows, None);
    assert_eq!(outliers(&tr, &QualityLimits::default()), [0, 3, 6]);
    let step = [
        (0.0, 0.0, 0.0, 0.0),
        (0.1, 0.0, 0.0, 0.0),
        (0.2, 3.0, 0.0, 0.0),
        (0.3, 3.0, 0.0, 0.0),
    ];
    assert!(outliers(&trajectory(&step, None), &QualityLimits::default()).is_empty());
}

/// Cleaning drops the spike and splits at the gap, counting both; without the options it
/// returns the trajectory as it is.
#[test]
fn cleaning_drops_spikes_and_splits_at_gaps() {
    let tr = faulty();
    let lim = QualityLimits::default();
    let (segs, c) = clean(&tr, &lim, true, true);
    assert_eq!(
        (c.outliers_dropped, c.non_increasing_dropped, c.segments),
        (1, 0, 2)
    );
    assert_eq!(segs[0].t, [0.0, 0.1, 0.2, 0.4, 0.5, 0.6, 0.7]);
    assert_eq!(segs[1].t, [1.5, 1.5, 1.6, 1.7]);
    assert_eq!(segs[0].x[3], 0.03);
    let (segs, c) = clean(&tr, &lim, false, false);
    assert_eq!((c.outliers_dropped, c.segments), (0, 1));
    assert_eq!(segs, std::slice::from_ref(&tr));
    let (segs, c) = clean(&tr, &lim, false, true);
    assert_eq!((segs[0].len(), segs[1].len(), c.segments), (8, 4, 2));
    // a step of exactly the gap threshold does not split
    let rows = [
        (0.0, 0.0, 0.0, 0.0),
        (0.5, 0.0, 0.0, 0.0),
        (1.125, 0.0, 0.0, 0.0),
    ];
    let (segs, c) = clean(&trajectory(&rows, None), &lim, false, true);
    assert_eq!((segs[0].len(), segs[1].len(), c.segments), (2, 1, 2));
}

#[test]
fn a_spike_is_judged_by_the_time_between_samples_and_its_nearer_neighbour() {
    let lim = QualityLimits::default();
    // far from both neighbours over 0.1 s steps: an outlier, at any clock offset
    let at = |t0: f64| {
        let rows: Vec<_> = (0..5)
            .map(|k| {
                (
                    t0 + 0.1 * k as f64,
                    [0.0, 0.01, 0.5, 0.02, 0.03][k],
                    1.0,
                    0.0,
                )
            })
            .collect();
        outliers(&trajectory(&rows, None), &lim)
    };
    assert_eq!(at(0.0), [2]);
    assert_eq!(at(100.0), [2]);
    // two samples exactly the reach of 0.1 s apart are not far; a nanometre more is
    let pair = |dx: f64| {
        outliers(
            &trajectory(&[(0.0, 0.0, 0.0, 0.0), (0.1, dx, 0.0, 0.0)], None),
            &lim,
        )
    };
    let reach = lim.max_speed * 0.1 + 0.05;
    assert_eq!(pair(reach), Vec::<usize>::new());
    assert_eq!(pair(reach + 1e-9), [0, 1]);
    // neighbours 0.2 m apart over 0.2 s are within their reach (0.25 m), not that of a
    // step of 0.1 s (0.15 m) or of none (0.1 m): a spike 1 m off between them is one
    let rows = [
        (0.0, -0.05, 0.0, 0.0),
        (0.1, 0.0, 0.0, 0.0),
        (0.2, 0.1, 1.0, 0.0),
        (0.3, 0.2, 0.0, 0.0),
        (0.4, 0.25, 0.0, 0.0),
    ];
    assert_eq!(outliers(&trajectory(&rows, None), &lim), [2]);
    // neighbours 0.515 m apart (beyond their reach of 0.25 m) are close to a spike only
    // within a tenth of its nearer neighbour's distance: 5 m (0.5 < 0.515) on either side
    // is not a spike; 5.25 m on both would be
    for (d_prev, d_next) in [(5.0, 5.25), (5.25, 5.0)] {
        let gap: f64 = 0.515;
        // the spike at d_prev from (0, 0) and d_next from (gap, 0)
        let px = (d_prev * d_prev - d_next * d_next + gap * gap) / (2.0 * gap);
        let py = (d_prev * d_prev - px * px).sqrt();
        let rows = [
            (0.0, -0.05, 0.0, 0.0),
            (0.1, 0.0, 0.0, 0.0),
            (0.2, px, py, 0.0),
            (0.3, gap, 0.0, 0.0),
            (0.4, gap + 0.05, 0.0, 0.0),
        ];
        let tr = trajectory(&rows, None);
        let d = |a: usize, b: usize| (tr.x[a] - tr.x[b]).hypot(tr.y[a] - tr.y[b]);
        assert!((d(1, 2) - d_prev).abs() < 1e-9 && (d(2, 3) - d_next).abs() < 1e-9);
        assert_eq!(
            outliers(&tr, &lim),
            Vec::<usize>::new(),
            "{d_prev}, {d_next}"
        );
        let mut both = rows;
        both[2] = (
            0.2,
            gap / 2.0,
            (5.25f64.powi(2) - (gap / 2.0).powi(2)).sqrt(),
            0.0,
        );
        assert_eq!(outliers(&trajectory(&both, None), &lim), [2]);
    }
}

#[test]
fn each_kind_has_its_own_words_and_findings_carry_them() {
    use FindingKind as K;
    let kinds = [
        K::Outlier,
        K::PositionJump,
        K::Gap,
        K::NonIncreasingTime,
        K::HeadingJump,
        K::TurnRateSpike,
        K::ZeroTwist,
    ];
    let words: std::collections::BTreeSet<&str> = kinds.iter().map(|k| k.describe()).collect();
    assert_eq!(words.len(), kinds.len());
    assert!(words.iter().all(|w| w.len() > 10), "{words:?}");
    assert_eq!(K::Gap.describe(), "gap in time");
    let found = findings(&faulty(), &QualityLimits::default());
    assert!(!found.is_empty());
    for f in found {
        assert_eq!(f.description, f.kind.describe());
    }
}

#[test]
fn findings_carry_their_worst_values_and_a_gap_starts_past_the_threshold() {
    // a spike at the first sample (5 m from the next) and one at 3 (2 m from 2); a step of
    // exactly 0.5 s (not a gap) then one of 0.625 s (a gap, timed at its start), then a
    // step back of 0.125 s
    let rows = [
        (0.0, 3.0, 4.0, 0.0),
        (0.125, 0.0, 0.0, 0.0),
        (0.25, 0.01, 0.05, 0.0),
        (0.375, 0.01, 2.05, 0.0),
        (0.5, 0.02, 0.07, 0.0),
        (1.0, 0.02, 0.07, 0.0),
        (1.625, 0.02, 0.07, 0.0),
        (1.5, 0.02, 0.07, 0.0),
    ];
    let found = findings(&trajectory(&rows, None), &QualityLimits::default());
    let of = |kind| found.iter().find(|f| f.kind == kind).unwrap();
    let out = of(FindingKind::Outlier);
    assert_eq!(out.first_indices, [0, 3]);
    assert!((out.worst.unwrap() - 2.0).abs() < 1e-12, "{:?}", out.worst);
    let gap = of(FindingKind::Gap);
    assert_eq!(
        (gap.count, gap.first_times.clone(), gap.worst),
        (1, vec![1.0], Some(0.625))
    );
    let back = of(FindingKind::NonIncreasingTime);
    assert_eq!(
        (back.first_indices.clone(), back.worst),
        (vec![7], Some(0.125))
    );
    assert_eq!(found.len(), 3, "{found:?}");
}

#[test]
fn a_position_jump_is_a_step_beyond_reach_in_either_axis_that_stays() {
    // 0.125 s steps (reach 0.175 m): y steps by 1 m at 3 and stays; x steps by exactly the
    // reach at 6 (not a jump)
    let lim = QualityLimits::default();
    let reach = lim.max_speed * 0.125 + 0.05;
    let y = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0];
    let x = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, reach, reach];
    let rows: Vec<_> = (0..8)
        .map(|k| (0.125 * k as f64, x[k], y[k], 0.0))
        .collect();
    let found = findings(&trajectory(&rows, None), &lim);
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(
        (found[0].kind, found[0].first_indices.clone()),
        (FindingKind::PositionJump, vec![3])
    );
    assert!((found[0].worst.unwrap() - 8.0).abs() < 1e-12);
}

#[test]
fn heading_jumps_and_turn_rate_spikes_start_past_their_thresholds() {
    // 0.125 s steps: a heading step is a jump beyond 3 rad/s × 0.125 s + 0.05 rad; steps of
    // 0.4 rad and of exactly the threshold are not, one of 1 rad (at 5) is; a logged turn
    // rate of exactly 3 rad/s is not a spike, 3.0001 rad/s (at 3) is
    let lim = QualityLimits::default();
    let thr = lim.max_turn_rate * 0.125 + 0.05;
    let yaw = [0.0, 0.4, 0.0, thr, 0.0, 1.0];
    let rows: Vec<_> = (0..6)
        .map(|k| (0.125 * k as f64, 0.0, 0.0, yaw[k]))
        .collect();
    let w = vec![0.0, 3.0, -3.0, -3.0001, 0.0, 0.0];
    let found = findings(&trajectory(&rows, Some(w)), &lim);
    let kinds: Vec<_> = found
        .iter()
        .map(|f| (f.kind, f.first_indices.clone()))
        .collect();
    assert_eq!(
        kinds,
        [
            (FindingKind::HeadingJump, vec![5]),
            (FindingKind::TurnRateSpike, vec![3])
        ]
    );
    assert_eq!(found[1].worst, Some(3.0001));
}
