//! End to end on the real Labyrinth log: `labyrinth.toml` through `estimate::core::Runner`
//! (framework source plumbing, framework `diff_drive_odometry`, this crate's `uwb_range`, the
//! framework's `ekf`), ATE against the ground truth, with and without the UWB sensor.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use estimate::core::{
    Alignment, BuildContext, ConfigFormat, EvalOptions, PipelineConfig, Runner, Trajectory,
    evaluate,
};
use estimate::manifold::SE2;
use estimate_plugin_uwb as _;

fn pipeline() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("labyrinth.toml")
}

/// Runs the pipeline (outputs dropped: the test computes the ATE itself), keeping the sensors
/// `keep` accepts; returns (ATE without alignment, ATE after SE(2) alignment).
fn ate(keep: impl Fn(&str) -> bool) -> (f64, f64) {
    let path = pipeline();
    // Everything but the outputs (they are last in the file): the test computes the ATE itself.
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.split("\n[[outputs]]").next().unwrap();
    let origin = path.display().to_string();
    let mut config = PipelineConfig::from_str(text, ConfigFormat::Toml, &origin).unwrap();
    config.sensors.retain(|s| keep(s.id()));
    let outcome = Runner::new(config, BuildContext::for_file(&path))
        .run()
        .unwrap();
    let result = outcome.result;
    let (mut stamps, mut poses) = (Vec::new(), Vec::new());
    for (t, key) in result.timeline.states() {
        stamps.push(t);
        poses.push(*result.estimate.values.get::<SE2, 3>(key).unwrap());
    }
    let estimate = Trajectory::from_se2(&stamps, &poses, None).unwrap();
    let reference = Trajectory::read_tum(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../data/tuc_chemnitz/Labyrinth_Indoor_UWB/Indoor_UWB_GT.tum"),
    )
    .unwrap();
    let eval = |align| {
        let options = EvalOptions {
            align,
            ..EvalOptions::default()
        };
        let s = evaluate(&reference, &estimate, &options).unwrap();
        assert_eq!(s.poses_matched, 233);
        s.ate_rmse
    };
    (eval(Alignment::None), eval(Alignment::Se2))
}

#[test]
fn ekf_with_uwb_beats_odometry_alone() {
    let (uwb_raw, uwb_se2) = ate(|_| true);
    let (odo_raw, odo_se2) = ate(|id| id != "uwb");
    eprintln!(
        "Labyrinth ATE RMSE: EKF odometry+UWB {uwb_raw:.3} m (unaligned), {uwb_se2:.3} m (SE2-aligned); \
         odometry only {odo_raw:.3} m (unaligned), {odo_se2:.3} m (SE2-aligned)"
    );
    // In the anchors' (= ground truth's) frame, without any alignment, the fused run is
    // decimetre-level (0.094 m when written), more than ten times better than odometry alone,
    // which cannot know where it started.
    assert!(uwb_raw < 0.15, "EKF+UWB ATE {uwb_raw} m");
    assert!(
        uwb_raw < 0.1 * odo_raw,
        "EKF+UWB {uwb_raw} m vs odometry {odo_raw} m"
    );
    // Given the best rigid alignment to the truth (an oracle), this short, clean odometry is
    // itself excellent (0.059 m): the fused run stays close (0.073 m) despite the ~0.12 m
    // range bias of the UWB (longer than the true distance, all four anchors).
    assert!(uwb_se2 < 0.15, "EKF+UWB aligned ATE {uwb_se2} m");
    assert!(odo_se2 < 0.15, "odometry aligned ATE {odo_se2} m");
}

#[test]
fn pipeline_file_loads_with_the_plugins_linked() {
    let config = PipelineConfig::load(pipeline()).unwrap();
    let ids: Vec<&str> = config.sensors.iter().map(|s| s.id()).collect();
    assert_eq!(ids, ["wheels", "start", "uwb"]);
    assert_eq!(config.outputs.len(), 2);
    assert!(config.reference.is_some());
}
