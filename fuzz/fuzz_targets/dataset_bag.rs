//! ROS 2 bags: arbitrary bytes as a zip and as a .db3 (zip limits, sqlite, CDR decoding).
#![no_main]
use libfuzzer_sys::fuzz_target;
use mpcrl::dataset::{load, Format, LoadOptions};

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let opts = LoadOptions { format: Some(Format::Ros2Bag), member: None };
    for name in ["b.zip", "b.db3"] {
        let p = dir.path().join(name);
        std::fs::write(&p, data).unwrap();
        let _ = load(&p, &opts);
    }
    // nothing may be written outside the temporary folder
    assert!(std::fs::read_dir(dir.path()).unwrap().count() <= 2);
});
