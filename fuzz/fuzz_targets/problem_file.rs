//! Problem files: parse, validate, and solve what validates (a short solve).
#![no_main]
use libfuzzer_sys::fuzz_target;
use mpcrl::input::parse_json;
use mpcrl::problem::{ProblemFile, RawProblem};
use mpcrl::solvers::{make_backend, BackendKind, BackendSettings, Nlp, SqpSettings};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(raw) = parse_json::<RawProblem>("fuzz", text) else { return };
    let Ok(file) = ProblemFile::validate("fuzz", raw) else { return };
    if file.spec.horizon_steps > 64 {
        return;
    }
    let p = file.problem();
    let s = SqpSettings { max_iter: 5, ..SqpSettings::default() };
    let mut b = make_backend(&BackendSettings::of(BackendKind::SQP, &s).unwrap()).unwrap();
    let x0 = vec![0.0; p.dim()];
    let mut x = vec![0.0; p.dim()];
    if let Ok(st) = b.solve(&p, &x0, &mut x) {
        for (i, v) in x.iter().enumerate() {
            assert!(*v >= p.lower()[i] && *v <= p.upper()[i], "action out of bounds");
        }
        let _ = st;
    }
    let _ = BackendKind::all();
});
