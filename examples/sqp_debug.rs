use mpcrl::problem::ProblemFile;
use mpcrl::solvers::*;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let f = ProblemFile::load(std::path::Path::new(&path)).unwrap();
    let p = f.problem();
    for mc in [1e-8, 1e-6, 1e-4, 1e-3] {
        for hm in [HessianMode::Exact, HessianMode::DampedBfgs] {
            let s = SqpSettings { min_curvature: mc, hessian: hm, ..SqpSettings::default() };
            let mut b = Sqp::new(s).unwrap();
            let mut x = vec![0.0; p.dim()];
            let st = b.solve(&p, &vec![0.0; p.dim()], &mut x).unwrap();
            let mut g = vec![0.0; p.dim()];
            p.cost_gradient(&x, &mut g);
            println!("{mc:e} {hm:?}: {} {} it {} pg {:.2e}", st.objective, st.status, st.iterations, st.projected_gradient);
            if mc == 1e-8 && hm == HessianMode::Exact {
                for i in 0..p.dim() { println!("   x {:+.6} g {:+.3e}", x[i], g[i]); }
            }
        }
    }
}
