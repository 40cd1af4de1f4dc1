//! Scan pairs per second for each matcher: simulated 360-beam scans (360° at 1°, furnished room)
//! and real consecutive pairs from the Intel lab excerpt (180 beams).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use estimate_manifold::{LieGroup, SE2};
use estimate_sensors::laser_sim::{LaserConfig, LaserSim, World};
use estimate_sensors::readers::carmen::{CarmenOptions, CarmenRecord, read_carmen};
use estimate_sensors::scan_matching::{
    IcpConfig, PointToLineIcp, PointToPointIcp, ScanMatcher, SearchWindow,
};
use nalgebra::Point2;

type Pair = (Vec<Point2<f64>>, Vec<Point2<f64>>);

fn sim_pairs() -> Vec<Pair> {
    let cfg = LaserConfig {
        angle_min: -core::f64::consts::PI,
        beams: 360,
        ..LaserConfig::default()
    };
    let mut laser = LaserSim::new(World::room_with_furniture(), cfg, 11).unwrap();
    (0..10)
        .map(|k| {
            let a = SE2::new(-2.0 + 0.3 * k as f64, -0.5 + 0.1 * k as f64, 0.2 * k as f64);
            let b = a.compose(&SE2::new(0.2, 0.03, 0.08));
            (laser.scan_points(&a), laser.scan_points(&b))
        })
        .collect()
}

fn real_pairs() -> Vec<Pair> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/laser/intel_excerpt.scans.txt"
    );
    let log = read_carmen(path, &CarmenOptions::default()).unwrap();
    let scans: Vec<Vec<Point2<f64>>> = log
        .records
        .iter()
        .filter_map(|r| match r {
            CarmenRecord::Laser { scan, .. } => Some(scan.points()),
            _ => None,
        })
        .collect();
    scans
        .windows(2)
        .map(|w| (w[0].clone(), w[1].clone()))
        .collect()
}

fn bench(c: &mut Criterion) {
    let matchers: Vec<(&str, Box<dyn ScanMatcher>)> = vec![
        (
            "point_to_point",
            Box::new(PointToPointIcp::new(IcpConfig {
                max_iterations: 100,
                ..IcpConfig::default()
            })),
        ),
        (
            "point_to_line",
            Box::new(PointToLineIcp::new(IcpConfig::default())),
        ),
        (
            "correlative+point_to_line",
            Box::new(PointToLineIcp::new(IcpConfig {
                search: Some(SearchWindow {
                    x: 0.5,
                    y: 0.5,
                    theta: 20f64.to_radians(),
                }),
                ..IcpConfig::default()
            })),
        ),
    ];
    for (set, pairs) in [("sim360", sim_pairs()), ("intel", real_pairs())] {
        let mut g = c.benchmark_group(format!("icp_{set}"));
        g.throughput(Throughput::Elements(pairs.len() as u64));
        g.sample_size(10);
        for (name, m) in &matchers {
            g.bench_function(*name, |b| {
                b.iter(|| {
                    for (r, cur) in &pairs {
                        let _ = std::hint::black_box(m.align(r, cur, &SE2::identity()));
                    }
                });
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
