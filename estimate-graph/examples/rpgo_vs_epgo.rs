//! RPGO vs EPGO (Knuth & Barooah, seed 002, Sec. V-B) on simulated 3D zig-zag pose graphs with
//! von Mises-Fisher rotation noise of concentration κ: mean ± std over seeded trials of the
//! rotation and position errors against the truth, and of the final costs in both metrics
//! (seed 002's product cost `f`, eq. 2/4, and the SE(3)-Log cost of LM). LM (the crate's
//! SE(3)-Log Levenberg-Marquardt with the edge information) is a reference.
//!
//! ```text
//! cargo run --release -p estimate-graph --example rpgo_vs_epgo -- [TRIALS] [POSES] [unweighted|information]
//! ```
#![allow(clippy::unwrap_used)]

use estimate_graph::product_graph::Weighting;
use estimate_graph::sim::{SimParams, TrialResult, compare_trial};

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (m, s)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trials: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
    let poses: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(30);
    let weighting = match args.get(3).map(String::as_str) {
        Some("information") => Weighting::Information,
        _ => Weighting::Unweighted,
    };
    let kappas = [1.0, 5.0, 10.0, 50.0, 100.0, 1000.0];
    let names = ["rgd (RPGO)", "epgo (EPGO)", "lm (SE3-Log)"];
    let start = std::time::Instant::now();
    println!(
        "{trials} trials x {poses} poses per κ, σ_t = {} m, weighting of rgd/epgo: {weighting:?}\n",
        SimParams::default().sigma_t
    );
    println!(
        "| κ | solver | rot err (deg) | pos err (m) | product cost f | SE3-Log cost | converged |"
    );
    println!("|---|---|---|---|---|---|---|");
    for &kappa in &kappas {
        let params = SimParams {
            poses,
            kappa,
            ..SimParams::default()
        };
        let results: Vec<[TrialResult; 3]> = (0..trials)
            .map(|t| compare_trial(&params, weighting, 1000 + t as u64).unwrap())
            .collect();
        for (s, name) in names.iter().enumerate() {
            let col = |f: &dyn Fn(&TrialResult) -> f64| {
                mean_std(&results.iter().map(|r| f(&r[s])).collect::<Vec<_>>())
            };
            let (rm, rs) = col(&|r| r.rotation_error.to_degrees());
            let (pm, ps) = col(&|r| r.position_error);
            let (fm, fs) = col(&|r| r.product_cost);
            let (lm, ls) = col(&|r| r.se_log_cost);
            let conv = results.iter().filter(|r| r[s].converged).count();
            println!(
                "| {kappa} | {name} | {rm:.3} ± {rs:.3} | {pm:.3} ± {ps:.3} | {fm:.4e} ± {fs:.2e} | {lm:.4e} ± {ls:.2e} | {conv}/{trials} |"
            );
        }
    }
    eprintln!("total {:.1} s", start.elapsed().as_secs_f64());
}
