//! Text recordings (normalised CSV, ROS 1 export, Waffle log): read, check, resample.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mpcrl::dataset::{prepare, PrepareOptions};

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.csv");
    std::fs::write(&p, data).unwrap();
    let opts = PrepareOptions { drop_outliers: data.first().is_some_and(|b| b & 1 == 1), split_at_gaps: data.first().is_some_and(|b| b & 2 == 2), ..PrepareOptions::default() };
    if let Ok(prep) = prepare(&p, &opts, 0.1) {
        for s in &prep.segments {
            assert!(s.t.iter().all(|t| t.is_finite()));
        }
    }
});
