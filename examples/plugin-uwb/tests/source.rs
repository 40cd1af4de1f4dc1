//! The `uwb_labyrinth` source on the real Labyrinth log, malformed input, and the ground truth.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use estimate::core::{BuildContext, ConfigFormat, SourceConfig, SourceError, parse_config};
use estimate::sensors::odometry::diff_drive::WheelReading;
use estimate_plugin_uwb::{
    LabyrinthConfig, OdometryIntegration, UwbRange, WheelLabels, ground_truth_to_tum,
    parse_ground_truth, parse_labyrinth, read_labyrinth,
};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/tuc_chemnitz/Labyrinth_Indoor_UWB")
        .join(name)
}

#[test]
fn parses_the_real_log() {
    let path = data("Indoor_UWB_Input.txt");
    let log = read_labyrinth(&path, &LabyrinthConfig::new(&path)).unwrap();
    assert_eq!(log.measurements.len(), 466);
    assert_eq!(log.count("uwb"), 233);
    assert_eq!(log.count("wheels"), 233);
    assert_eq!(
        log.stamp_range("uwb"),
        Some((0.127943992614746, 29.9021980762482))
    );
    assert_eq!(
        log.stamp_range("wheels"),
        Some((0.127943992614746, 29.9021980762482))
    );

    // Sorted by stamp, odometry first at equal stamps (file: all ranges, then all odometry).
    assert!(
        log.measurements
            .windows(2)
            .all(|w| w[0].stamp <= w[1].stamp)
    );
    assert_eq!(log.measurements[0].channel, "wheels");
    assert_eq!(log.measurements[0].origin.line, 234);
    assert_eq!(log.measurements[1].channel, "uwb");
    assert_eq!(log.measurements[1].origin.line, 1);

    let first = log.measurements[1].payload_as::<UwbRange>().unwrap();
    assert_eq!(first.anchor, "105");
    assert!((first.range - 2.95522014829822).abs() < 1e-15);
    assert_eq!(first.variance, Some(0.01));
    assert_eq!(first.anchor_position, Some([-0.02, -0.01, 0.0]));

    let anchors: BTreeSet<String> = log
        .measurements
        .iter()
        .filter_map(|m| m.payload_as::<UwbRange>())
        .map(|r| r.anchor.clone())
        .collect();
    assert_eq!(
        anchors.into_iter().collect::<Vec<_>>(),
        ["105", "107", "108", "109"]
    );

    // Odometry: the first reading anchors the chain, the robot stands still for ~1.3 s, and the
    // path length rolled is close to the ground truth's 9.2 m (PROVENANCE.md).
    let wheels: Vec<&WheelReading> = log
        .measurements
        .iter()
        .filter_map(|m| m.payload_as::<WheelReading>())
        .collect();
    assert_eq!(wheels[0], &WheelReading::new(0.0, 0.0));
    let rolled: f64 = wheels.iter().map(|w| 0.5 * (w.right + w.left)).sum();
    assert!((8.0..10.5).contains(&rolled), "rolled {rolled} m");
}

#[test]
fn integration_modes_differ_only_by_the_speed_used() {
    let text = "odom2diff 0 1 2 0 0.0785 0.0001 0.0001 0.0001\n\
                odom2diff 0.5 3 4 0 0.0785 0.0001 0.0001 0.0001\n";
    let file = Path::new("mem.txt");
    let mut cfg = LabyrinthConfig::new(file);
    cfg.wheel_labels = WheelLabels::AsDocumented;
    let get = |cfg: &LabyrinthConfig| {
        let log = parse_labyrinth(text, file, cfg).unwrap();
        *log.measurements[1].payload_as::<WheelReading>().unwrap()
    };
    assert_eq!(get(&cfg), WheelReading::new(1.0, 1.5));
    cfg.odometry_integration = OdometryIntegration::HoldPrevious;
    assert_eq!(get(&cfg), WheelReading::new(0.5, 1.0));
    cfg.odometry_integration = OdometryIntegration::HoldCurrent;
    assert_eq!(get(&cfg), WheelReading::new(1.5, 2.0));
    cfg.wheel_labels = WheelLabels::Swapped;
    assert_eq!(get(&cfg), WheelReading::new(2.0, 1.5));
}

fn parse_error(text: &str) -> String {
    let file = Path::new("bad_log.txt");
    match parse_labyrinth(text, file, &LabyrinthConfig::new(file)) {
        Err(e @ SourceError::Parse { .. }) => e.to_string(),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn malformed_lines_are_errors_at_file_and_line() {
    let good = "range2 0.1 2.9 0.01 -0.02 -0.01 105 0\n# a comment\n\n";
    let e = parse_error(&format!("{good}range2 0.2 abc 0.01 -0.02 -0.01 105 0\n"));
    assert!(e.starts_with("bad_log.txt:4: "), "{e}");
    assert!(e.contains("column 3 (range)") && e.contains("`abc`"), "{e}");

    let e = parse_error(&format!("{good}range2 0.2 2.9 0.01\n"));
    assert!(e.starts_with("bad_log.txt:4: "), "{e}");
    assert!(e.contains("needs 7 fields"), "{e}");

    let e = parse_error(&format!("{good}pose2 0.2 1 2 3\n"));
    assert!(e.starts_with("bad_log.txt:4: ") && e.contains("unknown measurement type `pose2`"));

    let e = parse_error(
        "odom2diff 0.1 1 1 0 0.0785 0.0001 0.0001 0.0001\nodom2diff 0.1 1 1 0 0.0785 0.0001 0.0001 0.0001\n",
    );
    assert!(
        e.starts_with("bad_log.txt:2: ") && e.contains("must increase"),
        "{e}"
    );

    let e = parse_error("odom2diff 0.1 1 NaN 0 0.0785 0.0001 0.0001 0.0001\n");
    assert!(
        e.starts_with("bad_log.txt:1: ") && e.contains("column 4 (v_left)"),
        "{e}"
    );

    let e = parse_error("range2 0.1 -1 0.01 0 0 105 0\n");
    assert!(
        e.starts_with("bad_log.txt:1: ") && e.contains("non-negative range"),
        "{e}"
    );
}

#[test]
fn the_source_plugin_builds_from_config_and_streams_in_order() {
    let text =
        r#"{"type": "uwb_labyrinth", "path": "Indoor_UWB_Input.txt", "odometry_channel": "odom"}"#;
    let cfg: Box<dyn SourceConfig> = parse_config(text, ConfigFormat::Json, "<test>").unwrap();
    let ctx = BuildContext::in_dir(data(""), "<test>").section("source");
    let mut source = cfg.build(&ctx).unwrap();
    let mut n = 0;
    let mut channels = BTreeSet::new();
    while let Some(m) = source.next_measurement() {
        let m = m.unwrap();
        channels.insert(m.channel.clone());
        n += 1;
    }
    assert_eq!(n, 466);
    assert_eq!(channels.into_iter().collect::<Vec<_>>(), ["odom", "uwb"]);

    let missing = r#"{"type": "uwb_labyrinth", "path": "nope.txt"}"#;
    let cfg: Box<dyn SourceConfig> = parse_config(missing, ConfigFormat::Json, "<test>").unwrap();
    let err = cfg.build(&ctx).err().unwrap().to_string();
    assert!(
        err.contains("source.path") && err.contains("nope.txt"),
        "{err}"
    );

    let unknown = r#"{"type": "uwb_labyrinth", "path": "x.txt", "chanel": "uwb"}"#;
    assert!(parse_config::<Box<dyn SourceConfig>>(unknown, ConfigFormat::Json, "<test>").is_err());
}

#[test]
fn a_read_error_mid_run_is_a_positioned_source_error() {
    let dir = std::env::temp_dir().join(format!("uwb_plugin_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("broken.txt");
    std::fs::write(
        &file,
        "range2 0.1 2.9 0.01 -0.02 -0.01 105 0\nrange2 0.2 2.9\n",
    )
    .unwrap();
    let cfg = LabyrinthConfig::new(&file);
    let mut source = cfg.build(&BuildContext::default()).unwrap();
    let err = source
        .next_measurement()
        .unwrap()
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("broken.txt:2:"), "{err}");
    assert!(source.next_measurement().is_none());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ground_truth_tum_matches_the_original() {
    let gt = data("Indoor_UWB_GT.txt");
    let rows = parse_ground_truth(&std::fs::read_to_string(&gt).unwrap(), &gt).unwrap();
    assert_eq!(rows.len(), 233);
    let tum = estimate::core::Trajectory::read_tum(data("Indoor_UWB_GT.tum")).unwrap();
    assert_eq!(tum.len(), rows.len());
    let generated =
        estimate::core::Trajectory::parse_tum(&ground_truth_to_tum(&rows), "<generated>").unwrap();
    for (i, (t, x, y)) in rows.iter().enumerate() {
        for traj in [&tum, &generated] {
            assert_eq!(traj.stamps[i], *t);
            let p = traj.poses[i].translation();
            assert_eq!((p.x, p.y, p.z), (*x, *y, 0.0));
        }
    }
    let e = parse_ground_truth("point2 0 1\n", Path::new("gt.txt")).unwrap_err();
    assert!(e.to_string().starts_with("gt.txt:1: "));
}
