//! Unit tests of the online TD critic (the offline fit has its own in `offline.rs`).

use super::*;

fn settings(buffer: usize) -> TdSettings {
    TdSettings {
        features: Features::Quadratic,
        buffer,
        gamma: 0.9,
        ridge: 1e-6,
        bounds: None,
        max_weight: 1e6,
    }
}

#[test]
fn a_bounded_update_keeps_every_weight_in_its_box_and_is_the_box_optimum() {
    // samples whose unbounded fit has negative weights
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let samples = [
        [1.0, 0.5, 0.2, 0.1, -0.3],
        [0.2, -0.8, 0.9, 0.2, 0.1],
        [-0.6, 0.3, -0.4, -0.1, 0.2],
        [0.5, 0.5, -0.9, 0.0, -0.2],
        [-0.3, -0.2, 0.6, 0.15, 0.0],
        [0.9, -0.1, 0.1, -0.2, 0.3],
        [0.1, 0.7, -0.2, 0.05, -0.1],
    ];
    let mut s = settings(7);
    s.features = Features::QuadNomix;
    s.gamma = 1.0;
    s.bounds = Some([0.0, 1e3]);
    let mut c = TdCritic::new(s.clone(), w, vec![1.0; 5]);
    for x in samples {
        c.push(x);
    }
    assert!(c.update());
    let th = c.theta().to_vec();
    assert!(th.iter().all(|v| (0.0..=1e3).contains(v)), "{th:?}");
    // the box optimum: no feasible move along a coordinate lowers J_c (projected gradient)
    let f = Features::QuadNomix;
    let prev = [1.0; 5];
    let jc = |t: &[f64]| -> f64 {
        let (mut p0, mut p1) = (vec![0.0; 5], vec![0.0; 5]);
        (1..samples.len())
            .map(|j| {
                f.eval(&samples[j - 1], &mut p0);
                f.eval(&samples[j], &mut p1);
                let e = dot(t, &p0) - dot(&prev, &p1) - running_cost(&w, &samples[j - 1]);
                0.5 * e * e
            })
            .sum()
    };
    let base = jc(&th);
    for i in 0..5 {
        for d in [1e-4, -1e-4] {
            let mut t = th.clone();
            t[i] = (t[i] + d).clamp(0.0, 1e3);
            assert!(
                jc(&t) >= base - 1e-9,
                "weight {i} moved by {d} lowers J_c: {th:?}"
            );
        }
    }
    // at least one bound is active (the unbounded fit leaves the box)
    let mut u = s.clone();
    u.bounds = None;
    u.ridge = 1e-9;
    let mut free = TdCritic::new(u, w, vec![1.0; 5]);
    for x in samples {
        free.push(x);
    }
    assert!(free.update());
    assert!(free.theta().iter().any(|v| *v < 0.0), "{:?}", free.theta());
    assert!(th.iter().any(|v| *v < 1e-6), "no bound active: {th:?}");
}

#[test]
fn update_zeroes_the_td_residuals_when_it_can() {
    // with 3 samples (2 residuals) and 15 weights the residuals can be made ~0
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let mut c = TdCritic::new(settings(3), w, vec![0.5; 15]);
    let samples = [
        [1.0, 0.5, 0.2, 0.1, -0.3],
        [0.9, 0.45, 0.15, 0.1, -0.2],
        [0.8, 0.4, 0.1, 0.05, 0.0],
    ];
    for s in samples {
        c.push(s);
    }
    let prev = c.theta().to_vec();
    assert!(c.update());
    let f = Features::Quadratic;
    let (mut p0, mut p1) = (vec![0.0; 15], vec![0.0; 15]);
    let mut sq = 0.0;
    for j in 1..3 {
        f.eval(&samples[j - 1], &mut p0);
        f.eval(&samples[j], &mut p1);
        let e = dot(c.theta(), &p0) - 0.9 * dot(&prev, &p1) - running_cost(&w, &samples[j - 1]);
        assert!(e.abs() < 1e-4, "residual {e}");
        sq += e * e;
    }
    // the RMS over the two residuals
    let rms = (sq / 2.0).sqrt();
    assert!(rms > 0.0);
    assert!(
        (c.last_td_rms() - rms).abs() <= 1e-6 * rms,
        "{} vs {rms}",
        c.last_td_rms()
    );
}

/// M = 2 gives one TD residual: min (ϑ·φ₀ − y)² + λ‖ϑ − ϑ⁻‖² has the closed form
/// ϑ = ϑ⁻ + φ₀ (y − ϑ⁻·φ₀)/(λ + ‖φ₀‖²), with y = ρ(χ₀) + γ ϑ⁻·φ₁; by hand for rcognita's
/// diagonal features, with the counters and the RMS residual |ϑ·φ₀ − y| after each update.
#[test]
fn update_with_two_samples_by_hand() {
    let s = TdSettings {
        features: Features::QuadNomix,
        buffer: 2,
        gamma: 0.9,
        ridge: 0.5,
        bounds: None,
        max_weight: 1e6,
    };
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let mut c = TdCritic::new(s, w, vec![0.0; 5]);
    assert_eq!((c.updates(), c.rejected()), (0, 0));
    assert!(c.last_td_rms().is_nan());
    c.push([1.0, 0.0, 0.0, 0.0, 0.0]);
    c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
    // φ₀ = (1, 0, 0, 0, 0), ϑ⁻ = 0: y = ρ(χ₀) = 1, ϑ₀ = 1/(0.5 + 1) = 2/3
    assert!(c.update());
    assert!((c.theta()[0] - 2.0 / 3.0).abs() < 1e-15, "{:?}", c.theta());
    assert!(c.theta()[1..].iter().all(|&t| t == 0.0), "{:?}", c.theta());
    assert!(
        (c.last_td_rms() - 1.0 / 3.0).abs() < 1e-15,
        "{}",
        c.last_td_rms()
    );
    assert_eq!((c.updates(), c.rejected()), (1, 0));
    // again, now ϑ⁻₀ = 2/3: y = 1 + 0.9·(2/3)·0.25 = 1.15, ϑ₀ = 2/3 + (1.15 − 2/3)/1.5
    assert!(c.update());
    let want = 2.0 / 3.0 + (1.15 - 2.0 / 3.0) / 1.5;
    assert!((c.theta()[0] - want).abs() < 1e-15, "{:?}", c.theta());
    assert!((c.last_td_rms() - (1.15 - want)).abs() < 1e-15);
    assert_eq!((c.updates(), c.rejected()), (2, 0));
    // a residual above 1: ρ(χ₀) = 30, λ = 3: ϑ₀ = 30/4 = 7.5, residual 7.5 − 30
    let s = TdSettings {
        ridge: 3.0,
        ..c.settings().clone()
    };
    let mut c = TdCritic::new(s, [30.0, 0.0, 0.0, 0.0, 0.0], vec![0.0; 5]);
    c.push([1.0, 0.0, 0.0, 0.0, 0.0]);
    c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
    assert!(c.update());
    assert_eq!(c.theta()[0], 7.5);
    assert_eq!(c.last_td_rms(), 22.5);
}

/// `max_weight` is the largest accepted |ϑᵢ|: a weight exactly on it is kept (ϑ₀ = 1/(λ + 1)
/// = 1/4 by the two-sample closed form above with λ = 3, exact in floating point: the
/// Cholesky factor of 4 is 2); a sample that is not a number leaves nothing to factorise and
/// the update is rejected, the weights kept.
#[test]
fn update_limits_and_rejections() {
    let s = TdSettings {
        features: Features::QuadNomix,
        buffer: 2,
        gamma: 0.9,
        ridge: 3.0,
        bounds: None,
        max_weight: 0.25,
    };
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let mut c = TdCritic::new(s.clone(), w, vec![0.0; 5]);
    c.push([1.0, 0.0, 0.0, 0.0, 0.0]);
    c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
    assert!(c.update(), "{:?}", c.theta());
    assert_eq!(c.theta()[0], 0.25);
    let mut c = TdCritic::new(s, w, vec![0.125; 5]);
    c.push([f64::NAN, 0.0, 0.0, 0.0, 0.0]);
    c.push([0.5, 0.0, 0.0, 0.0, 0.0]);
    assert!(!c.update());
    assert_eq!((c.updates(), c.rejected()), (0, 1));
    assert_eq!(c.theta(), &[0.125; 5][..]);
}

#[test]
fn buffer_keeps_the_last_m_samples() {
    let mut c = TdCritic::new(settings(2), [1.0; 5], vec![0.0; 15]);
    assert!(!c.update());
    for i in 0..5 {
        c.push([i as f64; 5]);
    }
    assert_eq!(c.buffer.len(), 2);
    assert_eq!(c.buffer[0][0], 3.0);
}

#[test]
fn diverging_update_is_rejected() {
    let mut s = settings(3);
    s.max_weight = 1e-3;
    let mut c = TdCritic::new(s, [1.0, 10.0, 1.0, 0.0, 0.0], vec![0.0; 15]);
    for s in [
        [1.0, 0.5, 0.2, 0.1, -0.3],
        [0.9, 0.45, 0.15, 0.1, -0.2],
        [0.8, 0.4, 0.1, 0.05, 0.0],
    ] {
        c.push(s);
    }
    assert!(!c.update());
    assert_eq!(c.rejected(), 1);
    assert_eq!(c.updates(), 0);
    assert_eq!(c.theta(), &[0.0; 15][..]);
}

/// The held-out residual of the newest transition by hand, with weights chosen by hand (diagonal
/// features, γ = ½): ϑ = (1, 2, 0, 0.5, 0.25), χₐ = (1, 0.5, 0, 0.2, −1) in the buffer and the new
/// χ_b = (0.5, 0, 0.1, 0.1, 2): ϑ·φ(χₐ) = 1 + 0.5 + 0.02 + 0.25 = 1.77, ϑ·φ(χ_b) = 0.25 + 0.005 +
/// 1 = 1.255, ρ(χₐ) = 1 + 2.5 = 3.5, so e = 1.77 − 0.6275 − 3.5 = −2.3575; ρ(χ_b) = 0.26. Scoring
/// does not change the buffer, and an empty buffer has no residual.
#[test]
fn the_heldout_residual_by_hand() {
    let mut s = settings(3);
    s.features = Features::QuadNomix;
    s.gamma = 0.5;
    let w = [1.0, 10.0, 1.0, 0.0, 0.0];
    let mut c = TdCritic::new(s, w, vec![1.0, 2.0, 0.0, 0.5, 0.25]);
    let (a, b) = ([1.0, 0.5, 0.0, 0.2, -1.0], [0.5, 0.0, 0.1, 0.1, 2.0]);
    assert_eq!(c.score(&a).heldout, None);
    c.push(a);
    let sc = c.score(&b);
    assert!((sc.heldout.unwrap() + 2.3575).abs() < 1e-12, "{sc:?}");
    assert!((sc.q - 1.255).abs() < 1e-12, "{sc:?}");
    assert!((sc.rho - 0.26).abs() < 1e-12, "{sc:?}");
    assert_eq!(c.buffer.len(), 1);
    // the quadratic features: Q̂ equals the matrix form of `cost::Critic` (another code path)
    let theta: Vec<f64> = (0..15).map(|i| 0.1 * i as f64 - 0.4).collect();
    let q = TdCritic::new(settings(3), w, theta.clone()).value(&b);
    let m = crate::cost::Critic {
        features: Features::Quadratic,
        theta,
    };
    assert!((q - m.value(&b)).abs() < 1e-12, "{q} vs {}", m.value(&b));
}

/// The weight change of an update by hand, by the two-sample closed form ϑ = ϑ⁻ + φ₀ (y −
/// ϑ⁻·φ₀)/(λ + ‖φ₀‖²): χ₀ = (1, 1, 0, 0, 0), φ₀ = (1, 1, 0, 0, 0), ϑ⁻ = (0, 0, 0, 0.3, 0.2), λ =
/// ½, y = ρ(χ₀) = 11, so ϑ moves by (4.4, 4.4, 0, 0, 0): ‖Δϑ‖ = 4.4√2. The action weights are
/// not moved (their features are 0 here): the action block stays diag(0.3, 0.2), eigenvalue 0.2.
#[test]
fn the_weight_change_of_an_update_by_hand() {
    let s = TdSettings {
        features: Features::QuadNomix,
        buffer: 2,
        gamma: 0.9,
        ridge: 0.5,
        bounds: None,
        max_weight: 1e6,
    };
    let mut c = TdCritic::new(s, [1.0, 10.0, 1.0, 0.0, 0.0], vec![0.0, 0.0, 0.0, 0.3, 0.2]);
    assert!(c.last_weight_change().is_nan());
    assert!((c.action_eig_min() - 0.2).abs() < 1e-15);
    c.push([1.0, 1.0, 0.0, 0.0, 0.0]);
    c.push([0.0; CHI]);
    assert!(c.update());
    assert!((c.theta()[0] - 4.4).abs() < 1e-12, "{:?}", c.theta());
    let want = 4.4 * 2f64.sqrt();
    assert!(
        (c.last_weight_change() - want).abs() < 1e-12,
        "{} vs {want}",
        c.last_weight_change()
    );
    assert!((c.action_eig_min() - 0.2).abs() < 1e-15);
}

/// The held-out trend by hand: four steps (halves of two), Q̂ = 0 and ρ = 1, 2, 3, 4, so the TD
/// targets ρ(χₖ₋₁) of steps 1, 2, 3 are 1, 2, 3. Residuals 0.5 (first half) and 0.2, 0.3
/// (second): relative sizes 0.5 and √((0.04 + 0.09)/(4 + 9)) = 0.1, a trend of 0.2.
#[test]
fn the_heldout_trend_by_hand() {
    use crate::critic::{EpisodeDiagnostics, Score};
    let mut d = EpisodeDiagnostics::new(0.5, 4);
    for (k, e) in [None, Some(0.5), Some(0.2), Some(-0.3)]
        .into_iter()
        .enumerate()
    {
        d.step(&Score {
            heldout: e,
            q: 0.0,
            rho: (k + 1) as f64,
        });
    }
    assert!((d.heldout_trend().unwrap() - 0.2).abs() < 1e-12);
    // a target of γQ̂ counts too: Q̂ = 2 at step 3 makes its target 3 + 0.5·2 = 4
    let mut d = EpisodeDiagnostics::new(0.5, 4);
    for (k, (e, q)) in [
        (None, 0.0),
        (Some(0.5), 0.0),
        (Some(0.2), 0.0),
        (Some(0.3), 2.0),
    ]
    .into_iter()
    .enumerate()
    {
        d.step(&Score {
            heldout: e,
            q,
            rho: (k + 1) as f64,
        });
    }
    let want = ((0.04f64 + 0.09) / (4.0 + 16.0)).sqrt() / 0.5;
    assert!((d.heldout_trend().unwrap() - want).abs() < 1e-12);
    // residuals in the first half only: no trend
    let mut d = EpisodeDiagnostics::new(0.5, 4);
    d.step(&Score {
        heldout: None,
        q: 0.0,
        rho: 1.0,
    });
    d.step(&Score {
        heldout: Some(-1.0),
        q: 0.0,
        rho: 1.0,
    });
    assert_eq!(d.heldout_trend(), None);
}
