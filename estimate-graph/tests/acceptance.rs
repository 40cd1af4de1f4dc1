//! Acceptance: Levenberg-Marquardt reaches the reference cost of data/g2o/README.md to 1e-6
//! relative (or lower) on every dataset, from the file's vertices and, for the edge-only files,
//! from odometry composition. Gauss-Newton is checked on the small files.
//!
//! In the test profile (opt-level 1, dependencies at 2) the whole set takes a few seconds; see
//! the timing printed by `cargo test -p estimate-graph --test acceptance -- --nocapture`.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use estimate_graph::{GnParams, Initialization, LmParams, OptimizeOptions, Solver, optimize_file};

const REFERENCE: [(&str, f64); 9] = [
    ("intel", 22.5021165),
    ("MIT", 385.119492),
    ("CSAIL", 20.2754417),
    ("manhattan", 1774.52054),
    ("kitti_05", 78.5519246),
    ("sphere2500", 675.700963),
    ("parking-garage", 0.634192400),
    ("smallGrid3D", 517.925332),
    ("tinyGrid3D", 9.31390943),
];

fn path(name: &str) -> String {
    format!("{}/../data/g2o/{name}.g2o", env!("CARGO_MANIFEST_DIR"))
}

fn run(name: &str, init: Initialization, solver: Solver) -> f64 {
    let reference = REFERENCE.iter().find(|(n, _)| *n == name).unwrap().1;
    let t = Instant::now();
    let out = optimize_file(
        path(name),
        &OptimizeOptions {
            solver,
            init,
            ..Default::default()
        },
    )
    .unwrap();
    let r = &out.report;
    let rel = (r.final_cost - reference) / reference;
    eprintln!(
        "{name:>15} {init:?}: {:.9} (ref {reference}, rel {rel:+.2e}) in {} iterations, {:.3} s solve, {:.3} s total, {:?}",
        r.final_cost,
        r.iterations,
        r.seconds,
        t.elapsed().as_secs_f64(),
        r.termination
    );
    assert!(r.converged, "{name}: {:?}", r.termination);
    // the reference values have 9 significant digits
    assert!(
        rel < 1e-6,
        "{name}: {} vs reference {reference}",
        r.final_cost
    );
    assert!(r.final_cost <= r.initial_cost);
    rel
}

#[test]
fn lm_reaches_reference_on_small_files() {
    for name in ["intel", "tinyGrid3D", "smallGrid3D"] {
        run(name, Initialization::Auto, Solver::Lm(LmParams::default()));
    }
}

#[test]
fn gn_reaches_reference_on_small_files() {
    for name in ["intel", "tinyGrid3D", "smallGrid3D", "CSAIL"] {
        run(name, Initialization::Auto, Solver::Gn(GnParams::default()));
    }
}

#[test]
fn lm_reaches_reference_on_every_dataset() {
    let t = Instant::now();
    for (name, _) in REFERENCE {
        run(name, Initialization::Auto, Solver::Lm(LmParams::default()));
    }
    eprintln!(
        "all datasets from vertices: {:.2} s",
        t.elapsed().as_secs_f64()
    );
}

#[test]
fn lm_reaches_reference_from_odometry_on_every_dataset() {
    let t = Instant::now();
    for (name, _) in REFERENCE {
        run(
            name,
            Initialization::Odometry,
            Solver::Lm(LmParams::default()),
        );
    }
    eprintln!(
        "all datasets from odometry: {:.2} s",
        t.elapsed().as_secs_f64()
    );
}
