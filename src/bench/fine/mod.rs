//! The fine prediction steps: the 1.2 s horizon at N = 12 … 120 (h = 1.2/N), cold
//! solves of the fine-step oracle (`benches/peers/fine_cases.py`: IPOPT's optima and its cold
//! times measured in the same run) and closed-loop MPC episodes at δ = h, with the growth
//! exponents per backend.
//!
//! - `measure`: the sweep's measurements (cold solves, closed loops, exponents);
//! - `verdict`: the targets judged from a sweep;
//! - `markdown`: the sweep's tables.

mod markdown;
mod measure;
mod verdict;

use mpcrl_solvers::BackendKind;

pub use markdown::markdown;
pub use measure::{fit_exponent, run};

/// The backends of the fine-step sweep: sqp, sqp-rti and lbfgs, and the peer panoc (cold only).
pub const FINE_BACKENDS: [BackendKind; 4] = [
    BackendKind::SQP,
    BackendKind::SQP_RTI,
    BackendKind::LBFGS,
    BackendKind::PANOC,
];

/// The backends of the fine-step closed loops.
pub const FINE_LOOP_BACKENDS: [BackendKind; 3] =
    [BackendKind::SQP, BackendKind::SQP_RTI, BackendKind::LBFGS];

/// Duration of each fine-step closed-loop episode [s].
pub const FINE_LOOP_DURATION_S: f64 = 20.0;
