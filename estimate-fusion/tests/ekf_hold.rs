//! The held previous state: a factor on the newest state and the one it was predicted from,
//! arriving in the next `add` (a stop factor after the odometry of the same wheel reading), is
//! applied exactly as if it had come in the same `add` as the prediction.
#![allow(clippy::unwrap_used)]

use estimate_core::{
    BetweenResidual, BinaryFactor, Diagonal, Estimator, Factor, Key, PriorResidual, SensorOutput,
    Timeline, UnaryFactor,
};
use estimate_fusion::{Ekf, EkfConfig, RejectReason};
use estimate_manifold::{Erased, LieGroup, Manifold, SE2};

fn between(a: Key, b: Key, z: SE2, sigmas: &[f64]) -> impl Factor + 'static {
    BinaryFactor::new(
        BetweenResidual::new(z),
        a,
        b,
        Box::new(Diagonal::from_sigmas(sigmas).unwrap()),
    )
    .unwrap()
}

fn fix(x: Key, at: SE2) -> impl Factor + 'static {
    UnaryFactor::new(
        PriorResidual::new(at),
        x,
        Box::new(Diagonal::from_sigmas(&[0.5, 0.5, 0.2]).unwrap()),
    )
    .unwrap()
}

/// Three states: odometry x0 → x1 → x2, a fix on each, and a stop factor on (x1, x2) in the
/// same `add` as the odometry that predicts x2 (`together`) or in the next one.
fn run(together: bool, fix_between: bool) -> (Ekf, [Key; 3]) {
    let config = EkfConfig {
        initial_sigma: Some(vec![0.3, 0.3, 0.1]),
        ..EkfConfig::default()
    };
    let mut ekf = Ekf::new(&config).unwrap();
    let mut timeline = Timeline::new();
    let x: [Key; 3] = [0.0, 1.0, 2.0].map(|t| timeline.state_at(t).unwrap());
    ekf.add(
        0.0,
        SensorOutput::new().with_initial(x[0], Box::new(Erased(SE2::identity()))),
    )
    .unwrap();
    ekf.add(
        0.0,
        SensorOutput::new().with_factor(fix(x[0], SE2::new(0.1, -0.2, 0.05))),
    )
    .unwrap();
    let odo = |a: Key, b: Key| between(a, b, SE2::new(1.0, 0.1, 0.2), &[0.2, 0.1, 0.15]);
    ekf.add(
        1.0,
        SensorOutput::new()
            .with_factor(odo(x[0], x[1]))
            .with_initial(x[1], Box::new(Erased(SE2::new(1.0, 0.1, 0.2)))),
    )
    .unwrap();
    ekf.add(
        1.0,
        SensorOutput::new().with_factor(fix(x[1], SE2::new(1.3, 0.0, 0.1))),
    )
    .unwrap();
    // The body stands still from t = 1: the odometry reads little, the stop factor says zero.
    let stop = between(x[1], x[2], SE2::identity(), &[0.01, 0.01, 0.01]);
    let still = between(x[1], x[2], SE2::new(0.05, 0.02, 0.01), &[0.2, 0.1, 0.15]);
    let mut predict = SensorOutput::new()
        .with_factor(still)
        .with_initial(x[2], Box::new(Erased(SE2::new(1.05, 0.1, 0.2))));
    if together {
        predict = predict.with_factor(stop);
        ekf.add(2.0, predict).unwrap();
    } else {
        ekf.add(2.0, predict).unwrap();
        if fix_between {
            ekf.add(
                2.0,
                SensorOutput::new().with_factor(fix(x[2], SE2::new(1.2, 0.1, 0.1))),
            )
            .unwrap();
        }
        ekf.add(2.0, SensorOutput::new().with_factor(stop)).unwrap();
    }
    (ekf, x)
}

#[test]
fn a_stop_factor_in_the_next_add_equals_one_in_the_same_add() {
    let (together, x) = run(true, false);
    let (next, _) = run(false, false);
    assert!(next.rejections().is_empty(), "{:?}", next.rejections());
    assert_eq!(next.counters().updates, together.counters().updates);
    for k in [x[1], x[2]] {
        let a: &SE2 = together.current().get(k).unwrap();
        let b: &SE2 = next.current().get(k).unwrap();
        assert!(a.minus(b).amax() < 1e-12, "{k}: {a:?} vs {b:?}");
        let (pa, pb) = (together.marginal(k).unwrap(), next.marginal(k).unwrap());
        assert!((pa - pb).amax() < 1e-12, "{k}");
    }
    // The stop moved x1 (the fix pulled it; the stop ties it to x2) and x1 left again.
    assert_eq!(next.layout().len(), 1);
    let x1: &SE2 = next.current().get(x[1]).unwrap();
    let x2: &SE2 = next.current().get(x[2]).unwrap();
    assert!(x1.minus(x2).norm() < 0.05, "tied: {x1:?} {x2:?}");
}

#[test]
fn an_update_in_between_ends_the_hold() {
    // A fix on x2 between the prediction and the stop factor changes the filter: the held
    // cross-covariance is stale, and the stop factor is rejected as before.
    let (ekf, _) = run(false, true);
    let reasons: Vec<RejectReason> = ekf.rejections().iter().map(|r| r.reason).collect();
    assert_eq!(reasons, [RejectReason::BeyondLag]);
}

/// The one-pass prediction (the old state replaced, without the joint of both) against the
/// joint-then-marginalise path the smoother's RTS capture takes: a named variable `n0` entering
/// after `x0` (so the old state is not the last block), observed with every fix, then a stop
/// factor re-reading the held state. Every filtered value, the layout and the joint covariance
/// agree after every `add`.
#[test]
fn the_one_pass_prediction_equals_the_joint_then_marginalised() {
    let run = |smoother: bool| {
        let config = EkfConfig {
            initial_sigma: Some(vec![0.3, 0.3, 0.1]),
            smoother,
            ..EkfConfig::default()
        };
        let mut ekf = Ekf::new(&config).unwrap();
        let mut timeline = Timeline::new();
        let landmark = Key::new('n', 0);
        let x0 = timeline.state_at(0.0).unwrap();
        let mut snapshots = Vec::new();
        let mut add = |ekf: &mut Ekf, t: f64, output: SensorOutput| {
            ekf.add(t, output).unwrap();
            let values: Vec<SE2> = ekf
                .layout()
                .slots()
                .iter()
                .map(|s| *ekf.current().get::<SE2, 3>(s.key).unwrap())
                .collect();
            snapshots.push((ekf.layout().clone(), ekf.covariance().clone(), values));
        };
        add(
            &mut ekf,
            0.0,
            SensorOutput::new().with_initial(x0, Box::new(Erased(SE2::identity()))),
        );
        add(
            &mut ekf,
            0.0,
            SensorOutput::new()
                .with_factor(fix(landmark, SE2::new(5.0, 1.0, 0.3)))
                .with_initial(landmark, Box::new(Erased(SE2::new(5.0, 1.0, 0.3)))),
        );
        let mut prev = x0;
        for k in 1..6 {
            let t = f64::from(k);
            let x = timeline.state_at(t).unwrap();
            let guess = ekf
                .current()
                .get::<SE2, 3>(prev)
                .unwrap()
                .compose(&SE2::new(1.0, 0.0, 0.1));
            add(
                &mut ekf,
                t,
                SensorOutput::new()
                    .with_factor(between(
                        prev,
                        x,
                        SE2::new(1.0, 0.05, 0.1),
                        &[0.2, 0.1, 0.15],
                    ))
                    .with_initial(x, Box::new(Erased(guess))),
            );
            let seen = SE2::new(5.0 - t, 1.0 - 0.1 * t, 0.3 - 0.1 * t);
            add(
                &mut ekf,
                t,
                SensorOutput::new().with_factor(between(x, landmark, seen, &[0.3, 0.3, 0.1])),
            );
            prev = x;
        }
        let x = timeline.state_at(6.0).unwrap();
        let guess = *ekf.current().get::<SE2, 3>(prev).unwrap();
        add(
            &mut ekf,
            6.0,
            SensorOutput::new()
                .with_factor(between(
                    prev,
                    x,
                    SE2::new(0.02, 0.0, 0.0),
                    &[0.2, 0.1, 0.15],
                ))
                .with_initial(x, Box::new(Erased(guess))),
        );
        add(
            &mut ekf,
            6.0,
            SensorOutput::new().with_factor(between(prev, x, SE2::identity(), &[0.01, 0.01, 0.01])),
        );
        (ekf, snapshots)
    };
    let (joint, a) = run(true);
    let (one_pass, b) = run(false);
    assert!(
        one_pass.rejections().is_empty(),
        "{:?}",
        one_pass.rejections()
    );
    assert_eq!(one_pass.counters(), joint.counters());
    assert_eq!(a.len(), b.len());
    for (i, ((la, pa, va), (lb, pb, vb))) in a.iter().zip(&b).enumerate() {
        assert_eq!(la, lb, "add {i}");
        assert!((pa - pb).amax() < 1e-12, "add {i}: {pa} vs {pb}");
        for (x, y) in va.iter().zip(vb) {
            assert!(x.minus(y).amax() < 1e-12, "add {i}: {x:?} vs {y:?}");
        }
    }
    // The landmark stayed in the filter ahead of the state, and the stop factor was applied on
    // the held state (one update more than the five landmark observations).
    let last = &b[b.len() - 1].0;
    assert_eq!(last.slots()[0].key, Key::new('n', 0));
    assert_eq!(one_pass.counters().updates, joint.counters().updates);
    assert_eq!(one_pass.counters().updates, 5 + 1);
}
