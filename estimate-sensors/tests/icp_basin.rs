//! Basin of convergence of each matcher on simulated room scans: every cell of a conservative box
//! of initial errors (rotation × translation, 20 seeded trials per cell) must converge in ≥ 95 %
//! of its trials, and the box beyond the plain PL-ICP basin must need the correlative search.
//! Only the asserted cells are run; the whole grid and the basins it gives are printed by
//! `cargo run --release -p estimate-sensors --example icp_basin` (same cells, same seeds).
#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

#[path = "support/icp_common.rs"]
mod icp_common;

use estimate_sensors::scan_matching::{
    IcpConfig, PointToLineIcp, PointToPointIcp, ScanMatcher, SearchWindow,
};
use icp_common::{BASIN_ROT_DEG, BASIN_TRANS, basin_cell};

const TRIALS: usize = 20;

/// Asserts every cell with rotation index ≤ `r` and translation index ≤ `t` converges in
/// ≥ 95 % of `trials`.
fn assert_box(matcher: &dyn ScanMatcher, r: usize, t: usize, trials: usize) {
    for ri in 0..=r {
        for ti in 0..=t {
            let rate = basin_cell(matcher, ri, ti, trials);
            assert!(
                rate >= 0.95,
                "{} converged in {:.0} % of the trials from {}° / {} m (needs ≥ 95 %)",
                matcher.name(),
                100.0 * rate,
                BASIN_ROT_DEG[ri],
                BASIN_TRANS[ti]
            );
        }
    }
}

fn correlative_pl_icp() -> PointToLineIcp {
    PointToLineIcp::new(IcpConfig {
        search: Some(SearchWindow {
            x: 1.2,
            y: 1.2,
            theta: 50f64.to_radians(),
        }),
        ..IcpConfig::default()
    })
}

#[test]
fn point_to_point_basin() {
    let m = PointToPointIcp::new(IcpConfig {
        max_iterations: 100,
        ..IcpConfig::default()
    });
    assert_box(&m, 0, 1, TRIALS);
}

#[test]
fn point_to_line_basin() {
    assert_box(&PointToLineIcp::new(IcpConfig::default()), 2, 1, TRIALS);
}

#[test]
fn correlative_seeded_basin_reaches_45_degrees_and_1_metre() {
    // The outer cells (45° with every translation, 1 m with every rotation) bound the box; the
    // inner ones are covered by their 10 first trials.
    let m = correlative_pl_icp();
    let (r, t) = (BASIN_ROT_DEG.len() - 1, BASIN_TRANS.len() - 1);
    for ri in 0..=r {
        for ti in 0..=t {
            let outer = ri == r || ti == t;
            let trials = if outer { TRIALS } else { TRIALS / 2 };
            let rate = basin_cell(&m, ri, ti, trials);
            assert!(
                rate >= 0.95,
                "correlative+PL-ICP converged in {:.0} % of {trials} trials from {}° / {} m",
                100.0 * rate,
                BASIN_ROT_DEG[ri],
                BASIN_TRANS[ti]
            );
        }
    }
}

#[test]
fn plain_point_to_line_fails_where_the_correlative_search_is_needed() {
    // Far outside the PL-ICP basin (45°, 1 m) the plain matcher must not claim convergence to
    // the truth as often: the search of the test above is what extends the basin.
    let rate = basin_cell(
        &PointToLineIcp::new(IcpConfig::default()),
        BASIN_ROT_DEG.len() - 1,
        BASIN_TRANS.len() - 1,
        TRIALS,
    );
    assert!(
        rate < 0.95,
        "plain PL-ICP converged in {:.0} % from 45° / 1 m",
        100.0 * rate
    );
}
