//! PL-ICP correspondence limit cycles (`scan_matching::limit_cycle`): on the moast-like setting
//! (181 beams over 180°, 1 cm range noise, 2 % dropouts, small motions, the identity as the
//! guess) a few pairs in a thousand make the re-association loop flip between correspondence
//! sets forever. The test searches seeded pairs for them and checks that each is resolved to the
//! lowest-cost iterate of its cycle with the flag set (an accurate pose whose covariance covers
//! its error), and that the same pair stays a typed `NotConverged` failure when the cycle is not
//! acceptable (`max_cycle_spread = 0`).
#![allow(clippy::unwrap_used)]

use estimate_manifold::{LieGroup, Manifold, SE2};
use estimate_sensors::laser_sim::{LaserConfig, LaserSim, World, true_alignment};
use estimate_sensors::scan_matching::{
    CovarianceMode, IcpConfig, MatchError, PointToLineIcp, ScanMatcher,
};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

#[path = "support/icp_common.rs"]
mod icp_common;
use icp_common::free_room_pose;

/// Pairs searched (nine of them cycle for these fixed seeds).
const SEARCH: u64 = 600;

fn laser() -> LaserConfig {
    LaserConfig {
        beams: 181,
        angle_min: -core::f64::consts::FRAC_PI_2,
        angle_increment: 1f64.to_radians(),
        dropout_probability: 0.02,
        ..LaserConfig::default()
    }
}

#[test]
fn limit_cycles_resolve_to_the_best_iterate() {
    // Censi's covariance with the true range σ (the consistent one, `tests/icp_covariance.rs`).
    let mut matcher = PointToLineIcp::new(IcpConfig::default());
    matcher.covariance = CovarianceMode::Censi {
        range_sigma: Some(0.01),
    };
    let mut strict = matcher.clone();
    strict.config.max_cycle_spread = 0.0;
    let mut found = 0;
    for seed in 0..SEARCH {
        let mut rng = SmallRng::seed_from_u64(seed);
        let a = free_room_pose(&mut rng);
        let motion = SE2::new(
            rng.random_range(-0.03..0.03),
            rng.random_range(-0.01..0.01),
            rng.random_range(-3f64..3.0).to_radians(),
        );
        let b = a.compose(&motion);
        let mut sim = LaserSim::new(World::room_with_furniture(), laser(), 7000 + seed).unwrap();
        let reference = sim.scan_points(&a);
        let current = sim.scan_points(&b);
        let truth = true_alignment(&a, &b);
        let Ok(al) = matcher.align(&reference, &current, &SE2::identity()) else {
            continue;
        };
        let Some(cycle) = al.limit_cycle else {
            continue;
        };
        found += 1;
        println!("seed {seed}: cycle {cycle:?}, iterations {}", al.iterations);
        assert!(cycle.period >= 2, "seed {seed}: period {}", cycle.period);
        assert!(cycle.spread > 0.0 && cycle.spread <= matcher.config.max_cycle_spread);
        // The chosen pose is accurate and its covariance (which includes the cycle's scatter)
        // covers its error: NEES below the 99.9 % χ²(3) quantile.
        let e = truth.minus(&al.pose);
        assert!(
            e.fixed_rows::<2>(0).norm() < 0.01 && e[2].abs() < 0.2f64.to_radians(),
            "seed {seed}: error {e:?}"
        );
        let nees = (e.transpose() * al.covariance.try_inverse().unwrap() * e)[0];
        assert!(nees < 16.27, "seed {seed}: NEES {nees}");
        // The scatter is part of the covariance: what remains is positive semi-definite.
        let rest = al.covariance - cycle.scatter;
        assert!(
            rest.symmetric_eigenvalues().min() > -1e-15,
            "seed {seed}: {rest:?}"
        );
        // Without acceptance the same pair is a typed failure, not a pose.
        match strict.align(&reference, &current, &SE2::identity()) {
            Err(MatchError::NotConverged { last_change, .. }) => {
                assert!(last_change > 0.0, "seed {seed}");
            }
            other => panic!("seed {seed}: expected NotConverged, got {other:?}"),
        }
    }
    // Nine pairs in these 600 cycle (period 2, spread 1.2-16 tolerances, errors ≤ 4 mm).
    assert!(found >= 3, "{found} limit cycles in {SEARCH} pairs");
}
