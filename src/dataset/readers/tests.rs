//! By-hand tests of the text readers: the table, its cells, the time-order rule, the three
//! formats and the heading derived from the path.

use super::*;
use std::f64::consts::PI;

fn file(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn time_may_go_back_at_five_percent_of_the_steps_at_most() {
    assert!(check_order("f", &[]).is_ok());
    // two samples: never refused
    assert!(check_order("f", &[1.0, 0.0]).is_ok());
    // 21 samples, 20 steps: one backward step is 5 %, allowed; two are refused
    let mut t: Vec<f64> = (0..21).map(f64::from).collect();
    t.swap(3, 4);
    assert!(check_order("f", &t).is_ok());
    t.swap(10, 11);
    let e = check_order("f", &t).unwrap_err().to_string();
    assert_eq!(
        e,
        "f: time is not sorted: it goes backwards at 2 of 20 steps"
    );
    // three samples, one step back of two: refused
    assert!(check_order("f", &[0.0, 2.0, 1.0]).is_err());
    // 40 samples, 39 steps: 5 % is 1.95, so two backward steps are refused
    let mut t: Vec<f64> = (0..40).map(f64::from).collect();
    t.swap(3, 4);
    t.swap(10, 11);
    let e = check_order("f", &t).unwrap_err().to_string();
    assert!(e.ends_with("backwards at 2 of 39 steps"), "{e}");
    // equal times are not backwards
    assert!(check_order("f", &[0.0, 0.0, 0.0]).is_ok());
}

#[test]
fn pairs_twists_and_cells() {
    assert_eq!(pair(None, None), None);
    let [a, b] = pair(Some(1.0), None).unwrap();
    assert!(a == 1.0 && b.is_nan());
    let [a, b] = pair(None, Some(2.0)).unwrap();
    assert!(a.is_nan() && b == 2.0);
    assert_eq!(pair(Some(1.0), Some(2.0)), Some([1.0, 2.0]));
    let mut tr = Trajectory::default();
    set_twist(&mut tr, vec![[0.99e-4, -0.99e-4]; 3]);
    assert!(tr.twist_all_zero && tr.twist.is_none());
    let mut tr = Trajectory::default();
    set_twist(&mut tr, vec![[0.0, 0.0], [0.0, -1e-4]]);
    assert!(!tr.twist_all_zero);
    assert_eq!(tr.twist, Some(vec![[0.0, 0.0], [0.0, -1e-4]]));
    let mut tr = Trajectory::default();
    set_twist(&mut tr, vec![[1e-4, 0.0]]);
    assert_eq!(
        (tr.twist_all_zero, tr.twist),
        (false, Some(vec![[1e-4, 0.0]]))
    );
}

#[test]
fn tables_name_the_line_and_the_column() {
    let read = |text: &str, req: &[&str]| read_table_from("f.csv".into(), text.as_bytes(), req);
    let tab = read("\u{feff} a , b,c\n1, ,x\n2,1e13,3\n", &["a", "b"]).unwrap();
    assert_eq!(tab.rows.len(), 2);
    let (l1, r1) = (&tab.rows[0].0, &tab.rows[0].1);
    let (l2, r2) = (&tab.rows[1].0, &tab.rows[1].1);
    assert_eq!((*l1, *l2), (2, 3));
    assert_eq!(tab.num(*l1, r1, "a").unwrap(), 1.0);
    assert_eq!(tab.opt(*l1, r1, "b").unwrap(), None);
    assert_eq!(tab.opt(*l1, r1, "absent").unwrap(), None);
    let e = |r: Result<f64, InputError>| r.unwrap_err().to_string();
    assert_eq!(
        e(tab.num(*l1, r1, "b")),
        "f.csv: line 2: column `b` is empty"
    );
    assert_eq!(
        e(tab.num(*l1, r1, "c")),
        "f.csv: line 2: column `c`: `x` is not a number"
    );
    assert!(e(tab.num(*l2, r2, "b")).starts_with("f.csv: line 3: column `b`: 1e13 is above"));
    assert_eq!(tab.num(*l2, r2, "c").unwrap(), 3.0);
    assert_eq!(tab.int(*l2, r2, "a").unwrap(), 2);
    let e2 = tab.int(*l1, r1, "c").unwrap_err().to_string();
    assert_eq!(
        e2,
        "f.csv: line 2: column `c`: `x` is not an integer time stamp"
    );
    let err = |text: &str| read(text, &["a"]).err().unwrap().to_string();
    assert_eq!(err("b,c\n1,2\n"), "f.csv: line 1: header has no column `a`");
    assert_eq!(err("a\n"), "f.csv: no data rows");
    assert_eq!(err(""), "f.csv: empty file (no header)");
    // one empty field in the first line is no header either
    assert_eq!(err("\"\"\n1\n"), "f.csv: empty file (no header)");
    assert_eq!(
        err("a,b\n1,2\n3\n"),
        "f.csv: line 3: 1 fields, expected 2 (truncated or malformed row)"
    );
}

#[test]
fn the_heading_points_to_the_next_sample_a_centimetre_away() {
    let x = [0.0, 0.005, 0.02, 0.02, 0.02];
    let y = [0.0, 0.0, 0.0, 0.005, 0.03];
    assert!(close(
        &derive_heading(&x, &y),
        &[0.0, 0.0, PI / 2.0, PI / 2.0, PI / 2.0]
    ));
    // exactly 1 cm counts as a move
    let h = derive_heading(&[0.0, 0.0], &[0.0, 0.01]);
    assert!(close(&h, &[PI / 2.0, PI / 2.0]), "{h:?}");
    assert!(close(&derive_heading(&[0.0; 3], &[0.0; 3]), &[0.0; 3]));
    assert!(derive_heading(&[], &[]).is_empty());
    // from (1, 1), a sample 5 mm aside is not yet a direction: the one 2 cm ahead is
    let h = derive_heading(&[1.0, 1.0, 1.02], &[1.0, 1.005, 1.0]);
    assert_eq!(h[0], 0.0);
    // leftwards across ±π: unwrapped
    let x = [0.0, -1.0, -2.0, -3.0];
    let y = [0.0, 0.1, 0.0, -0.1];
    let a = (0.1f64).atan2(1.0);
    assert!(close(
        &derive_heading(&x, &y),
        &[PI - a, PI + a, PI + a, PI + a]
    ));
}

#[test]
fn ros1_exports_read_stamps_quaternions_and_twists() {
    let dir = tempfile::tempdir().unwrap();
    let head = "%time,field.header.stamp,field.pose.pose.position.x,field.pose.pose.position.y,\
                field.pose.pose.orientation.x,field.pose.pose.orientation.y,\
                field.pose.pose.orientation.z,field.pose.pose.orientation.w,\
                field.twist.twist.linear.x,field.twist.twist.angular.z\n";
    let (s, c) = (0.4f64.sin(), 0.4f64.cos()); // yaw 0.8
    let (s2, c2) = ((PI / 2.0 - 0.05).sin(), (PI / 2.0 - 0.05).cos()); // yaw π − 0.1
    let text = format!(
        "{head}9,1000000000000000000,1,2,0,0,{s},{c},0.1,0.2\n\
         9,1000000000250000000,3,4,0,0,{s2},{c2},0.3,0.4\n\
         9,1000000000500000000,5,6,0,0,{},{},0,0\n",
        -s2, c2
    );
    let r = file(&dir, "r.csv", &text);
    let tr = read_ros1(&r).unwrap();
    assert_eq!(tr.source, r.display().to_string());
    assert_eq!(tr.t, [0.0, 0.25, 0.5]);
    assert_eq!(
        (tr.x.clone(), tr.y.clone()),
        (vec![1.0, 3.0, 5.0], vec![2.0, 4.0, 6.0])
    );
    assert!(close(&tr.yaw, &[0.8, PI - 0.1, PI + 0.1]), "{:?}", tr.yaw);
    assert_eq!(tr.twist, Some(vec![[0.1, 0.2], [0.3, 0.4], [0.0, 0.0]]));
    // all-zero twists are dropped, stamps that overflow are refused
    let zero = format!("{head}9,5,0,0,0,0,0,1,0,0\n9,6,0,0,0,0,0,1,0,0\n");
    let tr = read_ros1(&file(&dir, "z.csv", &zero)).unwrap();
    assert!(tr.twist.is_none() && tr.twist_all_zero);
    let far = format!(
        "{head}9,-170141183460469231731687303715884105728,0,0,0,0,0,1,0,0\n\
         9,1,0,0,0,0,0,1,0,0\n"
    );
    let e = read_ros1(&file(&dir, "far.csv", &far))
        .unwrap_err()
        .to_string();
    assert!(
        e.ends_with("far.csv: line 3: column `field.header.stamp`: too far from the first stamp"),
        "{e}"
    );
}

#[test]
fn waffle_logs_give_times_from_the_first_the_command_and_a_derived_heading() {
    let dir = tempfile::tempdir().unwrap();
    let text = "t,x,y,ref_x,ref_y,err,v,w\n\
                10.5,0,0,1,1,0,0.1,0.2\n\
                10.75,0,0.02,1,1,0,0.3,0.4\n\
                11.5,0,0.04,1,1,0,0.5,0.6\n";
    let w = file(&dir, "w.csv", text);
    let tr = read_waffle(&w).unwrap();
    assert_eq!(tr.source, w.display().to_string());
    assert_eq!(tr.t, [0.0, 0.25, 1.0]);
    assert_eq!(tr.y, [0.0, 0.02, 0.04]);
    assert!(close(&tr.yaw, &[PI / 2.0; 3]));
    assert!(tr.heading_derived);
    assert_eq!(tr.cmd, Some(vec![[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]));
    assert!(tr.twist.is_none());
}

#[test]
fn the_normalised_csv_keeps_partial_columns_as_nan_and_derives_a_missing_heading() {
    let dir = tempfile::tempdir().unwrap();
    let text = "t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,0.5,0.1,,,\n1,1,0,0.6,,0.2,0.3,0.4\n";
    let n = file(&dir, "n.csv", text);
    let tr = read_normalised(&n).unwrap();
    assert_eq!(tr.source, n.display().to_string());
    assert_eq!(tr.yaw, [0.5, 0.6]);
    assert!(!tr.heading_derived);
    let tw = tr.twist.unwrap();
    assert!(tw[0][0] == 0.1 && tw[0][1].is_nan() && tw[1][0].is_nan() && tw[1][1] == 0.2);
    let cmd = tr.cmd.unwrap();
    assert!(cmd[0][0].is_nan() && cmd[1] == [0.3, 0.4]);
    let text = "t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,,,,,\n1,0,1,,,,,\n";
    let tr = read_normalised(&file(&dir, "d.csv", text)).unwrap();
    assert!(tr.heading_derived && close(&tr.yaw, &[PI / 2.0; 2]));
    assert!(tr.twist.is_none() && tr.cmd.is_none() && !tr.twist_all_zero);
    let text = "t,x,y,yaw,v,omega,cmd_v,cmd_omega\n0,0,0,1,,,,\n1,0,1,,,,,\n";
    let e = read_normalised(&file(&dir, "e.csv", text))
        .unwrap_err()
        .to_string();
    assert!(e.ends_with("e.csv: line 3: column `yaw` is empty"), "{e}");
}
