//! The actor's cost+gradient performs no heap allocation (a counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use mpcrl::actor::{ActorProblem, ActorSpec, Controller};
use mpcrl::cost::{Critic, Features};
use mpcrl::model::Profile;
use mpcrl::solvers::Nlp;

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn cost_gradient_and_hessian_do_not_allocate() {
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
