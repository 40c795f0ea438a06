//! Box-constrained nonlinear programming backends for mpcrl.
//!
//! This crate knows nothing about robots. A problem implements [`Nlp`]: a dimension, box bounds, a
//! cost, a gradient written into a caller's buffer and, optionally, a dense Hessian. A backend
//! implements [`Backend`] and solves any such problem:
//!
//! | backend | method | bounds |
//! |---|---|---|
//! | [`Sqp`] | sequential quadratic programming; each box QP by KKT-checked active-set steps, Clarabel when no guess passes | native (box rows of the QP) |
//! | [`Lbfgs`] | argmin's L-BFGS with a Moré–Thuente line search, stopped by the harness's stationarity measure | `u = c + r·sin(z)` reparameterisation |
//! | [`NelderMead`] | argmin's Nelder–Mead simplex with restarts | projection plus a quadratic penalty outside the box |
//! | [`Panoc`] | OpEn's PANOC (`optimization_engine`), the external peer | projection onto the box |
//!
//! Every backend is one [`Entry`] of the registry (`registry.rs`): its name, typed settings with
//! their defaults, constructor, bounds text and provenance. The harness knows backends only by
//! their [`BackendKind`] key and [`BackendSettings`]; [`register`] adds one from outside the crate.
//! A backend's status is its own claim; judging it is the harness's ([`verify`]).
//!
//! How a backend ended ([`SolveStatus`]) is kept apart from why it could not run at all
//! ([`SolverError`]). Every backend reuses its workspace between calls.
#![warn(missing_docs)]
// index loops mirror the formulas in numerical kernels
#![allow(clippy::needless_range_loop)]

mod backend;
mod boxqp;
mod fault;
mod lbfgs;
mod nelder_mead;
mod nlp;
mod panoc;
mod registry;
pub(crate) mod sqp;
pub mod stationarity;
mod trace;
mod verify;

pub use backend::{
    check_problem, Backend, Extra, FailReason, SolveStats, SolveStatus, SolverError, EXTRA_NAMES,
    MAX_LBFGS_MEMORY,
};
pub use boxqp::box_qp;
pub use fault::{FaultInjector, Faults};
pub use lbfgs::{Lbfgs, LbfgsSettings};
pub use nelder_mead::{NelderMead, NelderMeadSettings};
pub use nlp::{projected_gradient_norm, Nlp, StageModel, Stagewise};
pub use panoc::{Panoc, PanocSettings};
pub use registry::{make_backend, register, BackendKind, BackendSettings, Entry};
pub use sqp::{
    HessianMode, Sqp, SqpSettings, DESCENT_FALLBACKS, QP_REDUCED, QP_REFINED, QP_SOLVES, QP_SPARSE,
    QP_STAGEWISE,
};
pub use stationarity::gradient_scale;
pub use trace::{relative_gap, time_to_reach, Traced};
pub use verify::{verify, Verification, DEFAULT_STATIONARITY_TOL, OBJECTIVE_MATCH_TOL};
