//! `examples/pipelines/moast_navigation.toml` (seed 001, Balakirsky et al.: INS vs skid-steer
//! odometry vs laser ICP odometry vs their fusion) run as committed, on the committed
//! `balakirsky_indoor` scenario (264 s, 25.9 m), for 2 seeds: the fusion's ATE is below each
//! single solution's (per seed for the INS and the encoders, on the mean for the laser), and per
//! seed the laser solution's ATE is below the INS's (the paper's finding that VO outperforms the
//! dead-reckoning solutions, at least the INS with its biased drift).
//!
//! The whole route, not a shorter one: on the first 63 s of it at 0.2 m/s the fusion (ATE
//! ≈ 0.068 m) is far worse than the laser alone (≈ 0.013 m), pulled by the INS's unmodelled 1 %
//! distance bias; the laser's advantage over the fusion goes only as its own drift grows.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use estimate::core::{BuildContext, Experiment, PipelineConfig};

struct TempDir(PathBuf);
impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("estimate-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("examples/pipelines")).unwrap();
        std::fs::create_dir_all(dir.join("examples/scenarios")).unwrap();
        Self(dir)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn fusion_beats_every_single_solution_and_laser_beats_the_ins() {
    let dir = TempDir::new("moast");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let pipeline = dir.0.join("examples/pipelines/moast_navigation.toml");
    std::fs::copy(
        root.join("examples/pipelines/moast_navigation.toml"),
        &pipeline,
    )
    .unwrap();
    std::fs::copy(
        root.join("examples/scenarios/balakirsky_indoor.toml"),
        dir.0.join("examples/scenarios/balakirsky_indoor.toml"),
    )
    .unwrap();
    let mut config = PipelineConfig::load(&pipeline).unwrap();
    let mc = config.monte_carlo.as_mut().unwrap();
    mc.runs = 2;
    let outcome = Experiment::new(config, BuildContext::for_file(&pipeline))
        .run()
        .unwrap();
    let ate = |variant: &str| -> Vec<f64> {
        let v = outcome.variant(variant).unwrap();
        assert_eq!(v.failures().count(), 0, "{variant} failed: {:?}", v.runs);
        v.runs
            .iter()
            .map(|r| r.value("metrics_json.eval.ate_rmse").unwrap())
            .collect()
    };
    let (ins, skid, laser, fusion) = (
        ate("ins"),
        ate("skid_steer"),
        ate("laser_icp"),
        ate("fusion"),
    );
    eprintln!(
        "ATE per seed: ins {ins:?}, skid_steer {skid:?}, laser_icp {laser:?}, fusion {fusion:?}"
    );
    // Per seed against the dead-reckoning solutions; against the laser (the closest: the fusion
    // was below it in 9 of the 10 seeds of the full route) on the mean over the seeds.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        mean(&fusion) < mean(&laser),
        "mean fusion ATE {} not below the laser's {}",
        mean(&fusion),
        mean(&laser)
    );
    for k in 0..2 {
        for (name, single) in [("ins", &ins), ("skid_steer", &skid)] {
            assert!(
                fusion[k] < single[k],
                "seed {k}: fusion ATE {} not below {name}'s {}",
                fusion[k],
                single[k]
            );
        }
        assert!(
            laser[k] < ins[k],
            "seed {k}: laser ATE {} not below the INS's {}",
            laser[k],
            ins[k]
        );
    }
    // The outputs of the first seed of each variant are kept: the plot of the error against time.
    for v in ["ins", "skid_steer", "laser_icp", "fusion"] {
        assert!(
            dir.0
                .join(format!("out/moast_navigation_{v}.png"))
                .is_file()
        );
    }
}
