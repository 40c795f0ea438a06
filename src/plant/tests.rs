//! The plants against the exact first-order response, an independent integration of the
//! delayed, lagged unicycle, and hand-computed sequences.

use super::*;

#[test]
fn lag_slows_the_response_and_noise_is_seeded() {
    let mut a = ModelPlant::new([0.0; 3], [0.0; 2], 0.0, 1);
    let mut b = ModelPlant::new([0.0; 3], [0.0; 2], 0.5, 1);
    a.apply([0.2, 0.0], 0.1);
    b.apply([0.2, 0.0], 0.1);
    assert!((a.pose()[0] - 0.02).abs() < 1e-12);
    // the exact first-order response from rest on a straight line, τ = 0.5 s, t = 0.1 s:
    // v(t) = v (1 − e^{−t/τ}), x(t) = v (t − τ (1 − e^{−t/τ}))
    let e = (-0.1f64 / 0.5).exp();
    let x = 0.2 * (0.1 - 0.5 * (1.0 - e));
    assert!((b.pose()[0] - x).abs() < 1e-12, "{:?} vs {x}", b.pose());
    assert!((b.velocity()[0] - 0.2 * (1.0 - e)).abs() < 1e-12);
    assert_eq!(b.pose()[1], 0.0);
    let mut n1 = ModelPlant::new([0.0; 3], [0.01, 0.01], 0.0, 42);
    let mut n2 = ModelPlant::new([0.0; 3], [0.01, 0.01], 0.0, 42);
    assert_eq!(n1.observe(), n2.observe());
    assert_ne!(n1.observe(), [0.0; 3]);
}

#[test]
fn delay_gain_and_two_lags_act_as_stated() {
    // a delay of half a period: the first command moves the robot for the second half only
    let act = Actuator {
        delay_s: 0.05,
        lag_s: [0.0, 0.0],
        gain: [0.5, 2.0],
    };
    let mut p = ModelPlant::with_actuator([0.0; 3], [0.0; 2], act, 1);
    p.apply([0.2, 0.0], 0.1);
    assert!(
        (p.pose()[0] - 0.5 * 0.2 * 0.05).abs() < 1e-12,
        "{:?}",
        p.pose()
    );
    p.apply([0.0, 0.3], 0.1);
    // the first command holds for 0.05 s more, then ω = 2 · 0.3 for 0.05 s
    assert!(
        (p.pose()[2] - 2.0 * 0.3 * 0.05).abs() < 1e-12,
        "{:?}",
        p.pose()
    );
    assert_eq!(p.velocity(), [0.0, 0.6]);
    // the lag of v only: ω follows at once
    let act = Actuator {
        delay_s: 0.0,
        lag_s: [0.2, 0.0],
        gain: [1.0, 1.0],
    };
    let mut q = ModelPlant::with_actuator([0.0; 3], [0.0; 2], act, 1);
    q.apply([0.2, 1.0], 0.1);
    let v = q.velocity();
    assert!(
        (v[0] - 0.2 * (1.0 - (-0.5f64).exp())).abs() < 1e-12,
        "{v:?}"
    );
    assert_eq!(v[1], 1.0);
    // a lag written as −0 (which the check accepts) is no lag: the same plant to the bit
    let minus_zero = Actuator {
        lag_s: [0.2, -0.0],
        ..act
    };
    assert!(minus_zero.check().is_ok());
    let mut r = ModelPlant::with_actuator([0.0; 3], [0.0; 2], minus_zero, 1);
    let mut q = ModelPlant::with_actuator([0.0; 3], [0.0; 2], act, 1);
    for _ in 0..3 {
        r.apply([0.2, 1.0], 0.1);
        q.apply([0.2, 1.0], 0.1);
    }
    assert_eq!(r.pose(), q.pose());
    assert_eq!(r.velocity(), q.velocity());
    // the default's one lag is the same plant as before (identical floating point)
    let mut a = ModelPlant::new([0.0; 3], [0.0; 2], 0.05, 1);
    let mut b = ModelPlant::with_actuator([0.0; 3], [0.0; 2], Actuator::lag(0.05), 1);
    a.apply([0.2, 0.5], 0.1);
    b.apply([0.2, 0.5], 0.1);
    assert_eq!(a.pose(), b.pose());
    assert!(Actuator::lag(0.1).check().is_ok());
    for (bad, field) in [
        (
            Actuator {
                delay_s: -1.0,
                ..Actuator::lag(0.0)
            },
            "delay_s",
        ),
        (
            Actuator {
                lag_s: [f64::NAN, 0.0],
                ..Actuator::lag(0.0)
            },
            "lag_s",
        ),
        (
            Actuator {
                gain: [0.0, 1.0],
                ..Actuator::lag(0.0)
            },
            "gain",
        ),
    ] {
        assert_eq!(bad.check().unwrap_err().0, field);
    }
}

/// The unicycle with delay, gains and lags integrated independently: RK4 on
/// (x, y, θ, v, ω)' = (v cos θ, v sin θ, ω, (g_v·u_v(t − d) − v)/τ_v, (g_ω·u_ω(t − d) − ω)/τ_ω),
/// with a lag of 0 meaning the velocity is the gained command itself, over the commands held
/// `dt` each; `h` divides the delay and `dt`.
fn reference(act: Actuator, commands: &[[f64; 2]], dt: f64, h: f64) -> [f64; 5] {
    let steps = (commands.len() as f64 * dt / h).round() as usize;
    let input = |t: f64| -> [f64; 2] {
        let k = ((t - act.delay_s) / dt + 1e-9).floor();
        if k < 0.0 {
            [0.0; 2]
        } else {
            let u = commands[(k as usize).min(commands.len() - 1)];
            [act.gain[0] * u[0], act.gain[1] * u[1]]
        }
    };
    let f = |s: [f64; 5], w: [f64; 2]| -> [f64; 5] {
        let vel = [0, 1].map(|i| if act.lag_s[i] > 0.0 { s[3 + i] } else { w[i] });
        let acc = [0, 1].map(|i| {
            if act.lag_s[i] > 0.0 {
                (w[i] - s[3 + i]) / act.lag_s[i]
            } else {
                0.0
            }
        });
        [
            vel[0] * s[2].cos(),
            vel[0] * s[2].sin(),
            vel[1],
            acc[0],
            acc[1],
        ]
    };
    let add = |s: [f64; 5], k: [f64; 5], c: f64| -> [f64; 5] {
        let mut o = s;
        for i in 0..5 {
            o[i] += c * k[i];
        }
        o
    };
    let mut s = [0.0; 5];
    for n in 0..steps {
        // the input is constant over a step (h divides the delay and dt): read it mid-step
        let w = input((n as f64 + 0.5) * h);
        let k1 = f(s, w);
        let k2 = f(add(s, k1, h / 2.0), w);
        let k3 = f(add(s, k2, h / 2.0), w);
        let k4 = f(add(s, k3, h), w);
        for i in 0..5 {
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        for i in 0..2 {
            if act.lag_s[i] <= 0.0 {
                s[3 + i] = w[i];
            }
        }
    }
    s
}

/// The model plant against the independent integration, for a delay that is not a multiple of
/// the period (several commands pending at once), unequal gains and lags, and each alone:
/// after seven periods of turning commands the heading and the velocities agree to round-off
/// (the lag is exact per substep) and the position within 2e-6 m (the plant moves each
/// substep of at most 5 ms under its mean velocity; 9e-7 m measured here).
#[test]
fn the_model_plant_is_the_delayed_lagged_unicycle() {
    let commands = [
        [0.2, 1.0],
        [0.15, -2.0],
        [0.22, 0.5],
        [-0.1, 2.4],
        [0.0, 0.0],
        [0.2, -1.2],
        [0.05, 0.3],
    ];
    let dt = 0.1;
    for act in [
        Actuator {
            delay_s: 0.15,
            lag_s: [0.12, 0.05],
            gain: [0.9, 1.3],
        },
        Actuator {
            delay_s: 0.25,
            lag_s: [0.0, 0.0],
            gain: [1.0, 0.7],
        },
        Actuator {
            delay_s: 0.0,
            lag_s: [0.3, 0.08],
            gain: [1.2, 1.0],
        },
        Actuator {
            delay_s: 0.05,
            lag_s: [0.0, 0.2],
            gain: [1.0, 1.0],
        },
    ] {
        let mut p = ModelPlant::with_actuator([0.0; 3], [0.0; 2], act, 1);
        for u in commands {
            p.apply(u, dt);
        }
        let r = reference(act, &commands, dt, 1e-5);
        let (pose, vel) = (p.pose(), p.velocity());
        let got = [pose[0], pose[1], pose[2], vel[0], vel[1]];
        for i in 0..5 {
            let tol = if i < 2 { 2e-6 } else { 1e-12 };
            assert!(
                (got[i] - r[i]).abs() < tol,
                "{act:?}: component {i}: plant {got:?} vs reference {r:?}"
            );
        }
    }
}

/// The actuator's limits are inclusive and every number is checked (each velocity's lag and
/// gain alone).
#[test]
fn actuator_limits_are_inclusive() {
    let edge = Actuator {
        delay_s: Actuator::MAX_DELAY_S,
        lag_s: [Actuator::MAX_LAG_S, 0.0],
        gain: [Actuator::MAX_GAIN, 1e-9],
    };
    assert!(edge.check().is_ok());
    let base = Actuator::lag(0.0);
    for (bad, field) in [
        (
            Actuator {
                delay_s: 5.000001,
                ..base
            },
            "delay_s",
        ),
        (
            Actuator {
                delay_s: f64::INFINITY,
                ..base
            },
            "delay_s",
        ),
        (
            Actuator {
                delay_s: f64::NAN,
                ..base
            },
            "delay_s",
        ),
        (
            Actuator {
                lag_s: [0.0, 100.5],
                ..base
            },
            "lag_s",
        ),
        (
            Actuator {
                lag_s: [-1e-9, 0.0],
                ..base
            },
            "lag_s",
        ),
        (
            Actuator {
                gain: [1.0, 10.5],
                ..base
            },
            "gain",
        ),
        (
            Actuator {
                gain: [1.0, -1.0],
                ..base
            },
            "gain",
        ),
        (
            Actuator {
                gain: [f64::INFINITY, 1.0],
                ..base
            },
            "gain",
        ),
    ] {
        assert_eq!(bad.check().unwrap_err().0, field, "{bad:?}");
    }
}

/// The noise is the seeded normal draws, position then heading, with either σ alone.
#[test]
fn observations_are_the_seeded_draws() {
    for sigma in [[0.01, 0.0], [0.0, 0.02], [0.01, 0.02]] {
        let pose = [1.0, -2.0, 0.5];
        let mut p = ModelPlant::new(pose, sigma, 0.0, 7);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let (np, nh) = (
            Normal::new(0.0, sigma[0]).unwrap(),
            Normal::new(0.0, sigma[1]).unwrap(),
        );
        for _ in 0..3 {
            let want = [
                pose[0] + np.sample(&mut rng),
                pose[1] + np.sample(&mut rng),
                pose[2] + nh.sample(&mut rng),
            ];
            assert_eq!(p.observe(), want, "{sigma:?}");
        }
        assert_eq!(p.pose(), pose);
    }
    let mut quiet = ModelPlant::new([1.0, 2.0, 3.0], [0.0; 2], 0.0, 7);
    assert_eq!(quiet.observe(), [1.0, 2.0, 3.0]);
}

/// The replay plant walks its poses one per action and stays on the last.
#[test]
fn the_replay_plant_walks_its_poses() {
    let poses = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.1], [2.0, 0.5, 0.2]];
    let mut r = ReplayPlant::new(poses.clone());
    assert_eq!((r.len(), r.is_empty()), (3, false));
    for (k, want) in poses.iter().enumerate() {
        assert_eq!((r.index(), r.pose(), r.observe()), (k, *want, *want));
        assert_eq!(r.finished(), k == 2);
        r.apply([1.0, 1.0], 0.1);
    }
    r.apply([0.0, 0.0], 0.1);
    assert_eq!((r.index(), r.pose()), (2, poses[2]));
    let one = ReplayPlant::new(vec![[5.0, 5.0, 0.0]]);
    assert!(one.finished());
}

/// A delay of exactly one period is the same plant given every command one period later, over
/// forty periods (times past 1 s, where the tolerance of the pending commands' times grows): the
/// delayed plant advances each period as one span of `dt` in the full 20 substeps, so even the
/// position, which depends on the substep count, agrees to round-off.
#[test]
fn a_delay_of_one_period_shifts_the_commands_by_one() {
    let act = Actuator {
        delay_s: 0.1,
        lag_s: [0.12, 0.05],
        gain: [0.9, 1.3],
    };
    let undelayed = Actuator {
        delay_s: 0.0,
        ..act
    };
    let mut p = ModelPlant::with_actuator([0.0; 3], [0.0; 2], act, 1);
    let mut q = ModelPlant::with_actuator([0.0; 3], [0.0; 2], undelayed, 1);
    let mut last = [0.0; 2];
    for k in 0..40 {
        let u = [
            0.2 * ((k as f64) * 0.7).sin(),
            2.0 * ((k as f64) * 0.3).cos(),
        ];
        p.apply(u, 0.1);
        q.apply(last, 0.1);
        last = u;
        for i in 0..3 {
            assert!(
                (p.pose()[i] - q.pose()[i]).abs() < 1e-12,
                "period {k}: {:?} vs {:?}",
                p.pose(),
                q.pose()
            );
        }
        for i in 0..2 {
            assert!(
                (p.velocity()[i] - q.velocity()[i]).abs() < 1e-12,
                "period {k}"
            );
        }
    }
}
