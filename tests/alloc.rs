//! The actor's cost+gradient performs no heap allocation (a counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::Profile;
use mpcrl::solvers::Nlp;

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (only the test thread measuring; the test
    /// harness's own threads allocate while reporting).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The counter is global: the tests of this file take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Counts this thread's allocations until dropped. Declared after the turn's lock guard, it is
/// dropped first: a finished test's thread stops counting before the next test may start, so
/// the test harness's own allocations on that thread (reporting the result) cannot land in the
/// next test's window (they did, 1 allocation in about 40 % of parallel runs).
struct Counted;

impl Counted {
    fn start() -> Self {
        COUNTED.with(|c| c.set(true));
        Counted
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        COUNTED.with(|c| c.set(false));
    }
}

#[test]
fn cost_gradient_and_hessian_do_not_allocate() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _counted = Counted::start();
    for controller in Controller::ALL {
        for n in [1, 2, 12, 48] {
            let spec = ActorSpec {
                controller,
                horizon_steps: n,
                pred_step: 0.1,
                weights: [1.0, 10.0, 1.0, 0.0, 0.0],
                gamma: 0.95,
                limits: Profile::Paper.limits(),
                critic: Some(Critic {
                    features: Features::Quadratic,
                    theta: (0..15).map(|k| k as f64 * 0.1 - 0.5).collect(),
                }),
            };
            let mut p = ActorProblem::new(spec, [-2.0, -2.0, 0.3]);
            let u: Vec<f64> = (0..p.dim()).map(|i| 0.1 * (i as f64).sin()).collect();
            let mut g = vec![0.0; p.dim()];
            let mut h = vec![0.0; p.dim() * p.dim()];
            let before = ALLOCS.load(Ordering::SeqCst);
            let mut acc = 0.0;
            for k in 0..100 {
                p.set_state([-2.0 + 0.01 * k as f64, -2.0, 0.3]);
                acc += p.cost_gradient(&u, &mut g);
                acc += p.cost(&u);
            }
            p.hessian(&u, &mut h);
            let after = ALLOCS.load(Ordering::SeqCst);
            assert!(acc.is_finite());
            assert_eq!(
                after - before,
                0,
                "{controller} N={n}: {} allocations",
                after - before
            );
        }
    }
}

/// Whole solves: after the first solve (which sizes the workspaces), the warm-started closed-loop
/// steps of sqp and sqp-rti allocate nothing, including the harness's verification (with or
/// without Clarabel QPs). PANOC's steps make one allocation each, inside the call into OpEn
/// (mpcrl's side keeps its bounds and start buffers): at most one per step is asserted.
/// argmin's L-BFGS and Nelder–Mead allocate inside argmin on every iteration (its parameter
/// vectors are owned values); their counts are printed, not asserted.
#[test]
fn whole_solves_do_not_allocate_after_the_first() {
    use mpcrl::runner::{Stepper, StepperOptions};
    use mpcrl::solvers::BackendKind;
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let _counted = Counted::start();
    for kind in [
        BackendKind::SQP,
        BackendKind::SQP_RTI,
        BackendKind::PANOC,
        BackendKind::LBFGS,
        BackendKind::NELDER_MEAD,
    ] {
        let spec = ActorSpec {
            controller: Controller::Mpc,
            horizon_steps: 12,
            pred_step: 0.1,
            weights: [1.0, 10.0, 1.0, 0.0, 0.0],
            gamma: 1.0,
            limits: Profile::Paper.limits(),
            critic: None,
        };
        let mut st = Stepper::new(spec, &StepperOptions::defaults(kind)).unwrap();
        let mut s = [-2.0, -2.0, 0.3];
        let step = |st: &mut Stepper, s: &mut [f64; 3]| {
            let r = st.step(*s);
            assert!(r.judged.usable(), "{kind}: {:?}", r.judged.outcome);
            *s = mpcrl::model::euler_step(*s, r.action, 0.1);
        };
        step(&mut st, &mut s);
        let before = ALLOCS.load(Ordering::SeqCst);
        for _ in 0..30 {
            step(&mut st, &mut s);
        }
        let n = ALLOCS.load(Ordering::SeqCst) - before;
        match kind {
            BackendKind::LBFGS | BackendKind::NELDER_MEAD => {
                eprintln!("{kind}: {n} allocations in 30 warm steps (inside argmin)")
            }
            BackendKind::PANOC => assert!(n <= 30, "{kind}: {n} allocations in 30 warm steps"),
            _ => assert_eq!(n, 0, "{kind}: {n} allocations in 30 warm steps"),
        }
    }
}
