//! Shared helpers of the ICP tests: simulated scan pairs in the furnished room.
#![allow(dead_code, clippy::unwrap_used)]

use estimate_manifold::{LieGroup, SE2};
use estimate_sensors::laser_sim::{LaserConfig, LaserSim, World, true_alignment};
use nalgebra::Point2;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// A sensor position inside the furnished room, clear of the furniture.
pub fn free_room_pose(rng: &mut SmallRng) -> SE2 {
    loop {
        let x = rng.random_range(-3.0..1.5);
        let y = rng.random_range(-2.5..2.5);
        let near_pillar = (-1.7..-0.3).contains(&x) && (-2.0..-0.6).contains(&y);
        if !near_pillar {
            return SE2::new(x, y, rng.random_range(-3.1..3.1));
        }
    }
}

/// A reference/current scan pair in the room: (reference points, current points, truth).
pub struct Pair {
    pub reference: Vec<Point2<f64>>,
    pub current: Vec<Point2<f64>>,
    pub truth: SE2,
}

/// A pair with a random true motion (≤ 0.3 m, ≤ 10°) between the scans.
pub fn room_pair(seed: u64, config: LaserConfig) -> Pair {
    let mut rng = SmallRng::seed_from_u64(seed);
    let a = free_room_pose(&mut rng);
    let motion = SE2::new(
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.15..0.15),
        rng.random_range(-10f64..10.0).to_radians(),
    );
    let b = a.compose(&motion);
    let mut sim = LaserSim::new(World::room_with_furniture(), config, seed ^ 0x5eed).unwrap();
    let reference = sim.scan_points(&a);
    let current = sim.scan_points(&b);
    Pair {
        reference,
        current,
        truth: true_alignment(&a, &b),
    }
}

/// `truth` perturbed by a rotation of `rot` (random sign) and a translation of length `trans`
/// in a random direction.
pub fn perturbed(truth: &SE2, rot: f64, trans: f64, rng: &mut SmallRng) -> SE2 {
    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let phi: f64 = rng.random_range(0.0..core::f64::consts::TAU);
    SE2::new(
        truth.x() + trans * phi.cos(),
        truth.y() + trans * phi.sin(),
        truth.theta() + sign * rot,
    )
}

/// Whether `est` is within 5 cm and 1° of `truth`.
pub fn close(est: &SE2, truth: &SE2) -> bool {
    let e = truth.inverse().compose(est);
    e.translation().norm() < 0.05 && e.theta().abs() < 1f64.to_radians()
}

/// The basin grid of the ICP basin test and example: initial rotation errors [deg] ...
pub const BASIN_ROT_DEG: [f64; 6] = [0.0, 5.0, 10.0, 20.0, 30.0, 45.0];
/// ... and initial translation errors [m].
pub const BASIN_TRANS: [f64; 4] = [0.0, 0.2, 0.5, 1.0];

/// The success rate of `matcher` in the basin cell `(BASIN_ROT_DEG[ri], BASIN_TRANS[ti])` over
/// `trials` seeded trials (trial `k` uses seed `1000 ri + 100 ti + k`, so a cell is the same
/// whether the whole grid or only a box of it is run): a room pair, the truth perturbed by the
/// cell's errors as the initial guess, success when the result is [`close`] to the truth.
pub fn basin_cell(
    matcher: &dyn estimate_sensors::scan_matching::ScanMatcher,
    ri: usize,
    ti: usize,
    trials: usize,
) -> f64 {
    let (rot, trans) = (BASIN_ROT_DEG[ri], BASIN_TRANS[ti]);
    let mut ok = 0;
    for k in 0..trials {
        let seed = 1000 * ri as u64 + 100 * ti as u64 + k as u64;
        let pair = room_pair(seed, LaserConfig::default());
        let mut rng = SmallRng::seed_from_u64(seed + 77);
        let guess = perturbed(&pair.truth, rot.to_radians(), trans, &mut rng);
        if let Ok(a) = matcher.align(&pair.reference, &pair.current, &guess) {
            if close(&a.pose, &pair.truth) {
                ok += 1;
            }
        }
    }
    ok as f64 / trials as f64
}
