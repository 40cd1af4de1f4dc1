//! Basin of convergence of each matcher on simulated room scans: sweep the initial rotation error
//! (0°, 5°, 10°, 20°, 30°, 45°) and translation error (0, 0.2, 0.5, 1.0 m), 20 seeded trials per
//! cell; print the success-rate table and the basin (largest errors converging in ≥ 95%), and
//! assert a conservative basin per matcher.
#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

#[path = "support/icp_common.rs"]
mod icp_common;

use estimate_sensors::laser_sim::LaserConfig;
use estimate_sensors::scan_matching::{
    IcpConfig, PointToLineIcp, PointToPointIcp, ScanMatcher, SearchWindow,
};
use icp_common::{close, perturbed, room_pair};
use rand::SeedableRng;
use rand::rngs::SmallRng;

const ROT_DEG: [f64; 6] = [0.0, 5.0, 10.0, 20.0, 30.0, 45.0];
const TRANS: [f64; 4] = [0.0, 0.2, 0.5, 1.0];
const TRIALS: usize = 20;

/// Success rates `[rot][trans]`.
fn sweep(matcher: &dyn ScanMatcher) -> [[f64; 4]; 6] {
    let mut table = [[0.0; 4]; 6];
    let start = std::time::Instant::now();
    for (ri, rot) in ROT_DEG.iter().enumerate() {
        for (ti, trans) in TRANS.iter().enumerate() {
            let mut ok = 0;
            for k in 0..TRIALS {
                let seed = 1000 * ri as u64 + 100 * ti as u64 + k as u64;
                let pair = room_pair(seed, LaserConfig::default());
                let mut rng = SmallRng::seed_from_u64(seed + 77);
                let guess = perturbed(&pair.truth, rot.to_radians(), *trans, &mut rng);
                if let Ok(a) = matcher.align(&pair.reference, &pair.current, &guess) {
                    if close(&a.pose, &pair.truth) {
                        ok += 1;
                    }
                }
            }
            table[ri][ti] = ok as f64 / TRIALS as f64;
        }
    }
    let runs = ROT_DEG.len() * TRANS.len() * TRIALS;
    println!(
        "\n{}: {runs} runs in {:.2} s ({:.2} ms/run incl. simulation)",
        matcher.name(),
        start.elapsed().as_secs_f64(),
        1e3 * start.elapsed().as_secs_f64() / runs as f64
    );
    println!("rot\\trans   0.0 m   0.2 m   0.5 m   1.0 m");
    for (ri, rot) in ROT_DEG.iter().enumerate() {
        let row: Vec<String> = table[ri]
            .iter()
            .map(|v| format!("{:6.0}%", 100.0 * v))
            .collect();
        println!("{rot:5.0}°   {}", row.join(" "));
    }
    table
}

/// Whether every cell with rot ≤ ROT_DEG[r] and trans ≤ TRANS[t] is at ≥ 95%.
fn holds(table: &[[f64; 4]; 6], r: usize, t: usize) -> bool {
    (0..=r).all(|i| (0..=t).all(|j| table[i][j] >= 0.95))
}

fn report_basin(name: &str, table: &[[f64; 4]; 6]) {
    let mut best = Vec::new();
    for r in 0..ROT_DEG.len() {
        for t in (0..TRANS.len()).rev() {
            if holds(table, r, t) {
                best.push(format!("{}°/{} m", ROT_DEG[r], TRANS[t]));
                break;
            }
        }
    }
    println!(
        "{name} basin (≥ 95% in the whole box up to): {}",
        best.join(", ")
    );
}

#[test]
fn point_to_point_basin() {
    let m = PointToPointIcp::new(IcpConfig {
        max_iterations: 100,
        ..IcpConfig::default()
    });
    let table = sweep(&m);
    report_basin("point_to_point", &table);
    assert!(
        holds(&table, 0, 1),
        "point-to-point must converge at 0° / 0.2 m"
    );
}

#[test]
fn point_to_line_basin() {
    let m = PointToLineIcp::new(IcpConfig::default());
    let table = sweep(&m);
    report_basin("point_to_line", &table);
    assert!(holds(&table, 2, 1), "PL-ICP must converge at 10° / 0.2 m");
}

#[test]
fn correlative_seeded_basin() {
    let m = PointToLineIcp::new(IcpConfig {
        search: Some(SearchWindow {
            x: 1.2,
            y: 1.2,
            theta: 50f64.to_radians(),
        }),
        ..IcpConfig::default()
    });
    let table = sweep(&m);
    report_basin("correlative+point_to_line", &table);
    assert!(
        holds(&table, 5, 3),
        "correlative-seeded PL-ICP must converge at 45° / 1 m"
    );
}
