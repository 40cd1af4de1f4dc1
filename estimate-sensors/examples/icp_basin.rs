//! The basin of convergence of each matcher on simulated room scans (the report behind
//! `tests/icp_basin.rs`, which asserts only the boxes): the initial rotation error (0°, 5°, 10°,
//! 20°, 30°, 45°) × translation error (0, 0.2, 0.5, 1.0 m), `TRIALS` seeded trials per cell; prints
//! the success-rate table and the basin (the largest errors of a box converging in ≥ 95 % of the
//! trials in every cell) of point-to-point ICP, PL-ICP and PL-ICP seeded by the correlative search.
//!
//! `cargo run --release -p estimate-sensors --example icp_basin -- [TRIALS]` (default 20)
#![allow(clippy::print_stdout)]

#[path = "../tests/support/icp_common.rs"]
mod icp_common;

use estimate_sensors::scan_matching::{
    IcpConfig, PointToLineIcp, PointToPointIcp, ScanMatcher, SearchWindow,
};
use icp_common::{BASIN_ROT_DEG, BASIN_TRANS, basin_cell};

/// Success rates `[rot][trans]` over the whole grid, printed as a table.
fn sweep(matcher: &dyn ScanMatcher, trials: usize) -> [[f64; 4]; 6] {
    let mut table = [[0.0; 4]; 6];
    let start = std::time::Instant::now();
    for (ri, row) in table.iter_mut().enumerate() {
        for (ti, cell) in row.iter_mut().enumerate() {
            *cell = basin_cell(matcher, ri, ti, trials);
        }
    }
    let runs = BASIN_ROT_DEG.len() * BASIN_TRANS.len() * trials;
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "\n{}: {runs} runs in {seconds:.2} s ({:.2} ms/run incl. simulation)",
        matcher.name(),
        1e3 * seconds / runs as f64
    );
    println!("rot\\trans   0.0 m   0.2 m   0.5 m   1.0 m");
    for (rot, row) in BASIN_ROT_DEG.iter().zip(&table) {
        let cells: Vec<String> = row.iter().map(|v| format!("{:6.0}%", 100.0 * v)).collect();
        println!("{rot:5.0}°   {}", cells.join(" "));
    }
    table
}

/// For each rotation row, the largest translation whose whole box is at ≥ 95 %.
fn basin(table: &[[f64; 4]; 6]) -> String {
    let holds = |r: usize, t: usize| (0..=r).all(|i| (0..=t).all(|j| table[i][j] >= 0.95));
    let mut best = Vec::new();
    for (r, rot) in BASIN_ROT_DEG.iter().enumerate() {
        if let Some(t) = (0..BASIN_TRANS.len()).rev().find(|t| holds(r, *t)) {
            best.push(format!("{rot}°/{} m", BASIN_TRANS[t]));
        }
    }
    best.join(", ")
}

fn main() {
    let trials = std::env::args().nth(1).map_or(20, |a| {
        a.parse().expect("TRIALS must be a positive integer")
    });
    let matchers: Vec<Box<dyn ScanMatcher>> = vec![
        Box::new(PointToPointIcp::new(IcpConfig {
            max_iterations: 100,
            ..IcpConfig::default()
        })),
        Box::new(PointToLineIcp::new(IcpConfig::default())),
        Box::new(PointToLineIcp::new(IcpConfig {
            search: Some(SearchWindow {
                x: 1.2,
                y: 1.2,
                theta: 50f64.to_radians(),
            }),
            ..IcpConfig::default()
        })),
    ];
    let names = [
        "point_to_point",
        "point_to_line",
        "correlative+point_to_line",
    ];
    for (name, m) in names.iter().zip(&matchers) {
        let table = sweep(m.as_ref(), trials);
        println!(
            "{name} basin (≥ 95% in the whole box up to): {}",
            basin(&table)
        );
    }
}
