//! The peers at their best: CasADi's solvers (`benches/peers/peers.py`: IPOPT single and
//! multiple shooting, fatrop, `sqpmethod` with HPIPM or DAQP, alpaqa) and OpEn's PANOC, each
//! judged by the harness's own verification, set against the backends.
//!
//! The peer script writes every peer's answers at each tolerance of its grid: cold solves from
//! zero of the fine-step cases, and closed loops warm-started from the shifted previous solution.
//! Here every answer is verified ([`mpcrl_solvers::verify`], relative stationarity 1e-6, the
//! claimed objective equal to the harness's), each peer is held at the loosest of its
//! tolerances whose cold answers all verify (its *matched* tolerance), and per case the fastest
//! verified peer is the reference of the ratios. An answer that does not verify is a failure.

mod compare;
mod file;
mod markdown;
mod targets;

use mpcrl_solvers::BackendKind;

pub use compare::{compare, held_tolerances};
pub use file::{judge, load_fine, verify_cold, FineProblem, VerifiedCold};
pub use markdown::{lead, markdown};

/// The peers the script must supply: a peer missing from the file, or marked unavailable, is
/// reported as missing (and fails the bench under CI).
pub const PEER_NAMES: [&str; 7] = [
    "ipopt-ss",
    "ipopt-ms",
    "fatrop",
    "sqp-hpipm",
    "sqp-hpipm-rti",
    "sqp-daqp",
    "alpaqa",
];

/// The backends set against the peers in the closed loops.
pub const LOOP_BACKENDS: [BackendKind; 4] = [
    BackendKind::SQP,
    BackendKind::SQP_RTI,
    BackendKind::LBFGS,
    BackendKind::PANOC,
];
