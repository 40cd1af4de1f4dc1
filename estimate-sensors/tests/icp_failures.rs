//! Typed failures: degenerate geometry (collinear points, a straight corridor), too few
//! correspondences, bad input, no convergence — never a silent wrong pose.
#![allow(clippy::unwrap_used)]

use estimate_manifold::SE2;
use estimate_sensors::laser_sim::{LaserConfig, LaserSim, World};
use estimate_sensors::scan_matching::{
    CorrelativeConfig, IcpConfig, MatchError, PointToLineIcp, PointToPointIcp, ScanMatcher,
    SearchWindow, correlative_search,
};
use nalgebra::Point2;

fn matchers() -> Vec<Box<dyn ScanMatcher>> {
    vec![
        Box::new(PointToPointIcp::new(IcpConfig::default())),
        Box::new(PointToLineIcp::new(IcpConfig::default())),
    ]
}

#[test]
fn collinear_points_are_degenerate() {
    let line: Vec<Point2<f64>> = (0..100)
        .map(|i| Point2::new(-2.0 + 0.04 * i as f64, 1.0))
        .collect();
    for m in matchers() {
        let r = m.align(&line, &line, &SE2::new(0.01, 0.0, 0.0));
        match r {
            Err(MatchError::Degenerate {
                eigenvalues,
                direction,
            }) => {
                // The free direction is the translation along the line (x).
                assert!(
                    direction[0].abs() > 0.9,
                    "{}: direction {direction:?}",
                    m.name()
                );
                assert!(eigenvalues[0] < 1e-3 * eigenvalues[2]);
            }
            other => panic!("{}: expected Degenerate, got {other:?}", m.name()),
        }
    }
}

#[test]
fn corridor_is_degenerate() {
    let mut sim = LaserSim::new(World::corridor(), LaserConfig::default(), 3).unwrap();
    let a = SE2::new(0.0, 0.0, 0.0);
    let b = SE2::new(0.3, 0.02, 0.02);
    let reference = sim.scan_points(&a);
    let current = sim.scan_points(&b);
    for m in matchers() {
        match m.align(&reference, &current, &SE2::new(0.0, 0.0, 0.0)) {
            Err(MatchError::Degenerate { direction, .. }) => {
                assert!(
                    direction[0].abs() > 0.9,
                    "{}: direction {direction:?}",
                    m.name()
                );
            }
            other => panic!("{}: expected Degenerate, got {other:?}", m.name()),
        }
    }
}

#[test]
fn l_hallway_is_not_degenerate() {
    let mut sim = LaserSim::new(World::l_hallway(), LaserConfig::default(), 4).unwrap();
    let a = SE2::new(3.2, 0.0, 0.3);
    let b = SE2::new(3.4, 0.05, 0.35);
    let reference = sim.scan_points(&a);
    let current = sim.scan_points(&b);
    let truth = estimate_sensors::laser_sim::true_alignment(&a, &b);
    let al = PointToLineIcp::new(IcpConfig::default())
        .align(&reference, &current, &SE2::new(0.0, 0.0, 0.0))
        .unwrap();
    let e = estimate_manifold::LieGroup::compose(
        &estimate_manifold::LieGroup::inverse(&truth),
        &al.pose,
    );
    assert!(
        e.translation().norm() < 0.02 && e.theta().abs() < 0.01,
        "{e}"
    );
}

#[test]
fn too_few_points_and_bad_input() {
    let few = vec![
        Point2::new(1.0, 0.0),
        Point2::new(1.0, 0.1),
        Point2::new(1.1, 0.3),
    ];
    for m in matchers() {
        assert!(matches!(
            m.align(&few, &few, &SE2::new(0.0, 0.0, 0.0)),
            Err(MatchError::TooFewCorrespondences { .. })
        ));
        assert!(matches!(
            m.align(&[], &few, &SE2::new(0.0, 0.0, 0.0)),
            Err(MatchError::InvalidInput(_))
        ));
        let nan = vec![Point2::new(f64::NAN, 0.0); 50];
        assert!(matches!(
            m.align(&nan, &nan, &SE2::new(0.0, 0.0, 0.0)),
            Err(MatchError::InvalidInput(_))
        ));
        assert!(matches!(
            m.align(&few, &few, &SE2::new(f64::INFINITY, 0.0, 0.0)),
            Err(MatchError::InvalidInput(_))
        ));
    }
    let bad = PointToLineIcp::new(IcpConfig {
        max_iterations: 0,
        ..IcpConfig::default()
    });
    assert!(matches!(
        bad.align(&few, &few, &SE2::new(0.0, 0.0, 0.0)),
        Err(MatchError::InvalidInput(_))
    ));
    let w = SearchWindow {
        x: -1.0,
        y: 0.0,
        theta: 0.0,
    };
    assert!(matches!(
        correlative_search(
            &few,
            &few,
            &SE2::new(0.0, 0.0, 0.0),
            &w,
            &CorrelativeConfig::default()
        ),
        Err(MatchError::InvalidInput(_))
    ));
}

#[test]
fn disjoint_scans_have_too_few_correspondences() {
    let mut sim = LaserSim::new(World::room_with_furniture(), LaserConfig::default(), 5).unwrap();
    let reference = sim.scan_points(&SE2::new(0.0, 0.0, 0.0));
    let far: Vec<Point2<f64>> = reference
        .iter()
        .map(|p| Point2::new(p.x + 50.0, p.y))
        .collect();
    for m in matchers() {
        assert!(
            matches!(
                m.align(&reference, &far, &SE2::new(0.0, 0.0, 0.0)),
                Err(MatchError::TooFewCorrespondences { .. })
            ),
            "{}",
            m.name()
        );
    }
}

#[test]
fn iteration_cap_gives_not_converged() {
    let mut sim = LaserSim::new(World::room_with_furniture(), LaserConfig::default(), 6).unwrap();
    let reference = sim.scan_points(&SE2::new(0.0, 0.0, 0.0));
    let current = sim.scan_points(&SE2::new(0.2, 0.1, 0.1));
    let cfg = IcpConfig {
        max_iterations: 1,
        ..IcpConfig::default()
    };
    let ms: Vec<Box<dyn ScanMatcher>> = vec![
        Box::new(PointToPointIcp::new(cfg)),
        Box::new(PointToLineIcp::new(cfg)),
    ];
    for m in ms {
        assert!(matches!(
            m.align(&reference, &current, &SE2::new(0.0, 0.0, 0.0)),
            Err(MatchError::NotConverged { iterations: 1, .. })
        ));
    }
}
