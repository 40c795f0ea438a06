//! By-hand tests of the trajectory type, format detection, resampling and the action rule.

use super::*;
use std::f64::consts::PI;

fn traj(t: &[f64], x: &[f64]) -> Trajectory {
    Trajectory {
        source: "hand".into(),
        t: t.to_vec(),
        x: x.to_vec(),
        y: x.iter().map(|v| 2.0 * v).collect(),
        yaw: x.iter().map(|v| -v).collect(),
        ..Trajectory::default()
    }
}

fn file(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn format_names_round_trip_and_an_unknown_one_is_refused() {
    let all = [
        (Format::Csv, "csv"),
        (Format::Ros2Bag, "ros2-bag"),
        (Format::Ros1Csv, "ros1-csv"),
        (Format::WaffleLog, "waffle-log"),
    ];
    for (f, name) in all {
        assert_eq!(f.to_string(), name);
        assert_eq!(name.parse::<Format>(), Ok(f));
    }
    let err = "bag".parse::<Format>().unwrap_err();
    assert!(err.contains("unknown format `bag`"), "{err}");
}

#[test]
fn a_trajectory_counts_poses_and_spans_its_samples() {
    let tr = traj(&[1.0, 1.5, 3.0], &[0.1, 0.2, 0.3]);
    assert_eq!(tr.len(), 3);
    assert!(!tr.is_empty());
    assert!(Trajectory::default().is_empty());
    assert_eq!(tr.pose(2), [0.3, 0.6, -0.3]);
    assert_eq!(tr.duration(), 2.0);
    assert_eq!(Trajectory::default().duration(), 0.0);
}

#[test]
fn retain_and_slice_keep_every_column_aligned() {
    let mut tr = traj(&[0.0, 1.0, 2.0, 3.0], &[10.0, 11.0, 12.0, 13.0]);
    tr.twist = Some(vec![[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]);
    tr.cmd = Some(vec![[0.0, 1.0], [0.0, 2.0], [0.0, 3.0], [0.0, 4.0]]);
    tr.heading_derived = true;
    tr.twist_all_zero = true;
    let s = tr.slice(1..3);
    assert_eq!(s.t, [1.0, 2.0]);
    assert_eq!(s.x, [11.0, 12.0]);
    assert_eq!(s.y, [22.0, 24.0]);
    assert_eq!(s.yaw, [-11.0, -12.0]);
    assert_eq!(s.twist, Some(vec![[2.0, 0.0], [3.0, 0.0]]));
    assert_eq!(s.cmd, Some(vec![[0.0, 2.0], [0.0, 3.0]]));
    assert!(s.heading_derived && s.twist_all_zero);
    assert_eq!(s.source, "hand");
    tr.retain_indices(&[true, false, false, true]);
    assert_eq!(tr.t, [0.0, 3.0]);
    assert_eq!(tr.x, [10.0, 13.0]);
    assert_eq!(tr.y, [20.0, 26.0]);
    assert_eq!(tr.yaw, [-10.0, -13.0]);
    assert_eq!(tr.twist, Some(vec![[1.0, 0.0], [4.0, 0.0]]));
    assert_eq!(tr.cmd, Some(vec![[0.0, 1.0], [0.0, 4.0]]));
}

#[test]
fn resampling_interpolates_the_pose_holds_the_twist_and_skips_repeated_times() {
    // times 0, 0.2, 0.2 (repeated: skipped), 0.1 (going back: skipped), 0.5; period 0.1
    let mut tr = traj(&[0.0, 0.2, 0.2, 0.1, 0.5], &[0.0, 1.0, 9.0, 9.0, 4.0]);
    tr.twist = Some(vec![
        [1.0, 0.0],
        [2.0, 0.0],
        [9.0, 0.0],
        [9.0, 0.0],
        [3.0, 0.0],
    ]);
    tr.cmd = Some(vec![
        [0.0, 5.0],
        [0.0, 6.0],
        [0.0, 9.0],
        [0.0, 9.0],
        [0.0, 7.0],
    ]);
    let (r, skipped) = tr.resample(0.1);
    assert_eq!(skipped, 2);
    assert_eq!(r.len(), 6);
    let x = [0.0, 0.5, 1.0, 2.0, 3.0, 4.0];
    for k in 0..6 {
        assert!((r.t[k] - 0.1 * k as f64).abs() < 1e-12, "t {k}");
        assert!((r.x[k] - x[k]).abs() < 1e-9, "x {k}: {}", r.x[k]);
        assert!((r.y[k] - 2.0 * x[k]).abs() < 1e-9, "y {k}");
        assert!((r.yaw[k] + x[k]).abs() < 1e-9, "yaw {k}");
    }
    let v: Vec<f64> = r.twist.as_ref().unwrap().iter().map(|u| u[0]).collect();
    assert_eq!(v, [1.0, 1.0, 2.0, 2.0, 2.0, 3.0]);
    let w: Vec<f64> = r.cmd.as_ref().unwrap().iter().map(|u| u[1]).collect();
    assert_eq!(w, [5.0, 5.0, 6.0, 6.0, 6.0, 7.0]);
    // the source and the flags are carried over, whichever way they are set
    assert_eq!(r.source, "hand");
    assert!(!r.heading_derived && !r.twist_all_zero);
    for (derived, zero) in [(true, false), (false, true)] {
        let mut tr = traj(&[0.0, 0.2], &[0.0, 1.0]);
        (tr.heading_derived, tr.twist_all_zero) = (derived, zero);
        let (r, _) = tr.resample(0.1);
        assert_eq!((r.heading_derived, r.twist_all_zero), (derived, zero));
    }
    // times relative to the first sample
    let (r, _) = traj(&[2.0, 2.3], &[1.0, 4.0]).resample(0.1);
    assert_eq!(r.len(), 4);
    assert!((r.t[3] - 0.3).abs() < 1e-12 && (r.x[1] - 2.0).abs() < 1e-9);
    // one sample: one sample; none: none
    let (r, _) = traj(&[5.0], &[1.0]).resample(0.1);
    assert_eq!((r.t.clone(), r.x.clone()), (vec![0.0], vec![1.0]));
    let (r, skipped) = Trajectory::default().resample(0.1);
    assert!(r.is_empty() && skipped == 0);
}

#[test]
fn only_the_default_name_of_a_missing_file_is_the_embedded_dataset() {
    assert_eq!(embedded(Path::new("default")), Some(EMBEDDED_CSV));
    assert_eq!(embedded(Path::new("no/such/recording.csv")), None);
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(embedded(dir.path()), None);
}

#[test]
fn unwrapping_keeps_the_first_angle_and_removes_jumps() {
    let mut a = [3.0, -3.0, 3.1, 0.5, 0.5 + PI];
    unwrap_angles(&mut a);
    let want = [3.0, 2.0 * PI - 3.0, 3.1, 0.5, 0.5 + PI];
    for k in 0..a.len() {
        assert!(
            (a[k] - want[k]).abs() < 1e-12,
            "{k}: {} vs {}",
            a[k],
            want[k]
        );
    }
    // steps within ±π are kept bit for bit (a wrap through rem_euclid would round them)
    let mut c = [0.0, 0.1, -0.6, 0.7];
    unwrap_angles(&mut c);
    let c2 = 0.1 + (-0.6 - 0.1);
    assert_eq!(c, [0.0, 0.1, c2, c2 + (0.7 - c2)]);
    // a step of exactly π is kept; one just beyond goes the other way
    let mut b = [0.0, PI, PI + PI + 0.1];
    unwrap_angles(&mut b);
    assert!(
        (b[1] - PI).abs() < 1e-12 && (b[2] - 0.1).abs() < 1e-12,
        "{b:?}"
    );
    let mut c = [0.0, -7.0];
    unwrap_angles(&mut c);
    assert!((c[1] - (2.0 * PI - 7.0)).abs() < 1e-12, "{}", c[1]);
}

#[test]
fn the_yaw_of_quaternions_by_hand() {
    let h = (0.5f64).sqrt();
    assert!(quaternion_yaw(0.0, 0.0, 0.0, 1.0).abs() < 1e-15);
    assert!((quaternion_yaw(0.0, 0.0, h, h) - PI / 2.0).abs() < 1e-12);
    assert!((quaternion_yaw(0.0, 0.0, -h, h) + PI / 2.0).abs() < 1e-12);
    // a roll of π/2 (x, w) has no yaw; the same roll after a yaw of π/3 has yaw π/3
    assert!(quaternion_yaw(h, 0.0, 0.0, h).abs() < 1e-12);
    let (s, c) = (PI / 6.0).sin_cos();
    let q = [h * c, h * s, h * s, h * c]; // yaw π/3 ∘ roll π/2
    assert!((quaternion_yaw(q[0], q[1], q[2], q[3]) - PI / 3.0).abs() < 1e-12);
}

#[test]
fn actions_come_from_the_command_then_the_twist_then_the_pose() {
    let mut tr = traj(&[0.0, 0.5, 0.5, 1.5], &[0.0, 1.0, 1.0, 1.0]);
    tr.y = vec![0.0, 0.0, 0.0, 2.0];
    tr.yaw = vec![0.0, 0.5, 0.5, PI / 2.0];
    let (a, from) = actions_of(&tr);
    assert_eq!(from, "differentiated from the pose");
    let want = [[2.0, 1.0], [0.0, 0.0], [2.0 * 0.5f64.sin(), PI / 2.0 - 0.5]];
    for k in 0..3 {
        for i in 0..2 {
            assert!((a[k][i] - want[k][i]).abs() < 1e-12, "{k},{i}: {:?}", a[k]);
        }
    }
    assert_eq!(a[3], a[2]);
    tr.twist = Some(vec![[0.1, 0.2]; 4]);
    assert_eq!(actions_of(&tr), (vec![[0.1, 0.2]; 4], "measured twist"));
    tr.cmd = Some(vec![[0.3, 0.4]; 4]);
    assert_eq!(actions_of(&tr), (vec![[0.3, 0.4]; 4], "logged command"));
    let (a, _) = actions_of(&traj(&[0.0], &[1.0]));
    assert_eq!(a, vec![[0.0, 0.0]]);
    // a path driven at 0.2 m/s along a heading turning 0.3 rad a step, from (1, 3), at uneven
    // steps: each speed and turn rate is recovered, the last sample holding the one before
    let t = [0.0, 0.5, 1.5, 2.0, 3.0, 3.25];
    let mut tr = traj(&t, &[0.0; 6]);
    (tr.x[0], tr.y[0]) = (1.0, 3.0);
    for k in 0..6 {
        tr.yaw[k] = 0.3 * k as f64;
        if k > 0 {
            let step = 0.2 * (t[k] - t[k - 1]);
            tr.x[k] = tr.x[k - 1] + step * tr.yaw[k - 1].cos();
            tr.y[k] = tr.y[k - 1] + step * tr.yaw[k - 1].sin();
        }
    }
    let (a, _) = actions_of(&tr);
    for k in 0..5 {
        let w = 0.3 / (t[k + 1] - t[k]);
        assert!(
            (a[k][0] - 0.2).abs() < 1e-12 && (a[k][1] - w).abs() < 1e-12,
            "{k}: {:?}",
            a[k]
        );
    }
    assert_eq!(a[5], a[4]);
}

#[test]
fn formats_are_detected_by_content() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[u8], Format); 7] = [
        ("a", b"t,x,y,yaw,v\n0,0,0,0,0\n", Format::Csv),
        ("b", b"\xef\xbb\xbf t,x,y,yaw\n", Format::Csv),
        ("c", b"%time,field.header.stamp\n", Format::Ros1Csv),
        ("d", b"t,x,y,ref_x,ref_y\n", Format::WaffleLog),
        ("e", b"PK\x03\x04rest", Format::Ros2Bag),
        ("f", b"SQLite format 3\0", Format::Ros2Bag),
        ("g", b"\x89MCAP0\r\n", Format::Ros2Bag),
    ];
    for (name, bytes, want) in cases {
        assert_eq!(detect(&file(&dir, name, bytes)).unwrap(), want, "{name}");
    }
    assert_eq!(detect(dir.path()).unwrap(), Format::Ros2Bag);
    assert_eq!(detect(Path::new(EMBEDDED_NAME)).unwrap(), Format::Csv);
    let err = detect(&file(&dir, "h", b"")).unwrap_err().to_string();
    assert!(err.ends_with("h: empty file"), "{err}");
    let err = detect(&file(&dir, "i", b"time,x\n1,2\n"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("i: line 1: unrecognised header `time,x`"),
        "{err}"
    );
    assert_eq!(
        first_bytes(&file(&dir, "j", &[7u8; 40]), "j").unwrap(),
        [7u8; 16]
    );
}

#[test]
fn preparing_refuses_resampling_beyond_its_limit() {
    let dir = tempfile::tempdir().unwrap();
    // two samples 2000 s apart at 0.01 s: 200001 planned, over the floor of 100000
    let sparse = file(
        &dir,
        "sparse.csv",
        b"t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,0,,,,\n2000,0,0,0,,,,\n",
    );
    let err = prepare(&sparse, &PrepareOptions::default(), 0.01)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("would make 200001 samples (limit 100000)"),
        "{err}"
    );
    // 999 s at 0.01 s: 99901 planned, within it
    let ok = file(
        &dir,
        "ok.csv",
        b"t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,0,,,,\n999,0,0,0,,,,\n",
    );
    let p = prepare(&ok, &PrepareOptions::default(), 0.01).unwrap();
    assert_eq!(p.format, Format::Csv);
    assert_eq!(p.raw.len(), 2);
    assert_eq!(p.segments.iter().map(|s| s.len()).sum::<usize>(), 99_901);
    // exactly at the limit: 99999 s at 1 s plans 100000
    let at = file(
        &dir,
        "at.csv",
        b"t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,0,,,,\n99999,0,0,0,,,,\n",
    );
    let p = prepare(&at, &PrepareOptions::default(), 1.0).unwrap();
    assert_eq!(p.segments[0].len(), 100_000);
    // 2001 samples (one time repeated, dropped and counted) raise the limit to 200100: 150001
    // planned are within it
    let mut csv = String::from("t,x,y,yaw,v,omega,cmd_v,cmd_omega\n");
    for t in (0..1999).chain([1998, 150_000]) {
        csv.push_str(&format!("{t},0,0,0,,,,\n"));
    }
    let many = file(&dir, "many.csv", csv.as_bytes());
    let p = prepare(&many, &PrepareOptions::default(), 1.0).unwrap();
    assert_eq!((p.raw.len(), p.segments[0].len()), (2001, 150_001));
    assert_eq!(p.cleaning.non_increasing_dropped, 1);
}

#[test]
fn an_inspection_reports_rates_over_the_positive_steps_and_counts_by_kind() {
    let dir = tempfile::tempdir().unwrap();
    // steps 0.1, 0, 0, 0.3, 0.3 s: median rate over the positive ones 1/0.3 Hz, mean 5/0.7 Hz
    let p = file(
        &dir,
        "r.csv",
        b"t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,0,,,,\n0.1,0,0,0,,,,\n0.1,0,0,0,,,,\n\
          0.1,0,0,0,,,,\n0.4,0,0,0,,,,\n0.7,0,0,0,,,,\n",
    );
    let i = inspect(&p, &PrepareOptions::default(), 0.1).unwrap();
    assert_eq!((i.samples, i.format), (6, Format::Csv));
    assert_eq!(i.path, p.display().to_string());
    assert!((i.duration_s - 0.7).abs() < 1e-12);
    assert!(
        (i.rate_hz_median - 1.0 / 0.3).abs() < 1e-9,
        "{}",
        i.rate_hz_median
    );
    assert!(
        (i.rate_hz_mean - 5.0 / 0.7).abs() < 1e-9,
        "{}",
        i.rate_hz_mean
    );
    assert_eq!(i.fields.yaw, "logged");
    assert!(i.fields.pose && !i.fields.twist && !i.fields.cmd && !i.fields.twist_all_zero);
    let by_kind: Vec<(&str, usize)> = i
        .findings_by_kind
        .iter()
        .map(|(k, n)| (k.as_str(), *n))
        .collect();
    assert_eq!(by_kind, [("non-increasing-time", 2)]);
    assert_eq!((i.resampled_dt_s, i.resampled_samples), (0.1, 8));
}
