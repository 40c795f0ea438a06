//! tune.md: every point of a tuning run as a table row, then the recommendation.

use crate::results::tune::Tune;

/// Markdown of a tuning result.
pub fn markdown(t: &Tune) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "| controller | backend | horizon [s] | h [s] | N | cost mean | p50 [ms] | p95 [ms] | p99 [ms] | max [ms] | misses of δ | stabilised | verified | Pareto |");
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for p in &t.points {
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {:.2} | {} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.2} | {:.1} % | {} |",
            p.controller,
            p.backend,
            p.horizon_s,
            p.pred_step,
            p.horizon_steps,
            p.cost_mean,
            p.latency_p50_s * 1e3,
            p.latency_p95_s * 1e3,
            p.latency_p99_s * 1e3,
            p.latency_max_s * 1e3,
            if p.steps > 0 {
                format!("{}/{} (δ = {} s)", p.deadline_misses, p.steps, p.dt_s)
            } else {
                "–".to_string()
            },
            p.stabilised_fraction,
            100.0 * p.success_rate,
            if p.pareto { "yes" } else { "" }
        );
    }
    let _ = writeln!(s);
    match &t.recommended {
        Some(r) => {
            let _ = writeln!(
                s,
                "Recommended under a p95 budget of {} ms: {} with {}, horizon {:.1} s (N = {}, h = {} s): cost {:.2}, p95 {:.3} ms.",
                t.latency_budget_s * 1e3, r.controller, r.backend, r.horizon_s, r.horizon_steps, r.pred_step, r.cost_mean, r.latency_p95_s * 1e3
            );
        }
        None => {
            let _ = writeln!(
                s,
                "No point meets the p95 budget of {} ms.",
                t.latency_budget_s * 1e3
            );
        }
    }
    for r in &t.recommended_per_controller {
        let _ = writeln!(
            s,
            "- {}: {} at {:.1} s (N = {}): cost {:.2}, p95 {:.3} ms",
            r.controller,
            r.backend,
            r.horizon_s,
            r.horizon_steps,
            r.cost_mean,
            r.latency_p95_s * 1e3
        );
    }
    let _ = writeln!(s, "\n{} episodes.", t.episodes);
    s
}
