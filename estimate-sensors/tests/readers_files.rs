//! Readers on small committed excerpts of the real datasets (tests/data/readers/README.md) and
//! on malformed lines, whose errors must name the file, the line and the field.
#![allow(clippy::unwrap_used)]

use std::f64::consts::PI;

use estimate_core::KittiStamps;
use estimate_sensors::laser::LaserScan;
use estimate_sensors::readers::carmen::{
    CarmenOptions, CarmenRecord, parse_clf, parse_odom_txt, parse_scans_txt, read_carmen,
};
use estimate_sensors::readers::csv::{
    CsvEnuColumns, CsvGnssColumns, CsvOptions, CsvPoseColumns, CsvTable,
};
use estimate_sensors::readers::gps_files::{
    parse_robot_localization_gps, parse_victoria_aa3_gps, read_victoria_gps,
};
use estimate_sensors::readers::kitti::read_kitti;
use estimate_sensors::readers::{OnError, ReaderError};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/readers");

fn at(e: &ReaderError) -> (usize, String) {
    (e.line().unwrap(), e.field().unwrap().to_string())
}

#[test]
fn robot_localization_gps_fix_csv() {
    let path = format!("{DIR}/robot_localization_gps_fix.csv");
    let mut t = CsvTable::read(&path, &CsvOptions::default()).unwrap();
    assert_eq!(t.header.len(), 11);
    let fixes = CsvGnssColumns::robot_localization().read(&mut t).unwrap();
    assert_eq!(fixes.len(), 5);
    let f = &fixes[0];
    assert_eq!(f.line, 2);
    assert!((f.stamp - 1_432_235_498.039_09).abs() < 1e-5);
    assert_eq!((f.value.lat, f.value.lon), (42.375812, -71.14739466666667));
    assert!((f.value.alt - 7.3).abs() < 1e-9);
    let c = f.value.covariance_matrix().unwrap();
    assert_eq!(
        (c[(0, 0)], c[(1, 1)], c[(2, 2)], c[(0, 1)]),
        (0.81, 0.81, 3.24, 0.0)
    );
    // The preset wrapper agrees.
    let text = std::fs::read_to_string(&path).unwrap();
    let (same, skipped) = parse_robot_localization_gps(&text, &path, OnError::Fail).unwrap();
    assert_eq!(same, fixes);
    assert!(skipped.is_empty());
}

#[test]
fn csv_malformed_rows_and_columns() {
    let text = "stamp_s,latitude_deg,longitude_deg\n1.0,42.0,-71.0\n2.0,4x.0,-71.0\n3.0,42.0\n4.0,95.0,0.0\n5.0,42.0,-71.0\n";
    let cols = CsvGnssColumns {
        stamp: "stamp_s".into(),
        stamp_scale: 1.0,
        lat: "latitude_deg".into(),
        lon: "longitude_deg".into(),
        alt: None,
        var_east: None,
        var_north: None,
        var_up: None,
    };
    // fail: the short row (line 4) fails while reading the table
    let e = CsvTable::parse(text, "g.csv", &CsvOptions::default()).unwrap_err();
    assert_eq!(at(&e), (4, "row".into()));
    assert!(
        e.to_string()
            .starts_with("g.csv:4: field `row`: expected 3 fields"),
        "{e}"
    );
    // skip: every bad row listed with its line and column, the good ones kept
    let skip = CsvOptions {
        on_error: OnError::Skip,
        ..CsvOptions::default()
    };
    let mut t = CsvTable::parse(text, "g.csv", &skip).unwrap();
    let fixes = cols.read(&mut t).unwrap();
    assert_eq!(fixes.iter().map(|f| f.line).collect::<Vec<_>>(), vec![2, 6]);
    let errs: Vec<_> = t.skipped.iter().map(at).collect();
    assert_eq!(
        errs,
        vec![
            (4, "row".into()),
            (3, "latitude_deg".into()),
            (5, "latitude_deg".into())
        ]
    );
    let ReaderError::Parse {
        found, expected, ..
    } = &t.skipped[1]
    else {
        panic!()
    };
    assert_eq!(
        (found.as_str(), expected.as_str()),
        ("4x.0", "a finite number")
    );
    // A mapped column missing from the header is an error naming the column.
    let mut t = CsvTable::parse("t,a,b\n1,2,3\n", "h.csv", &CsvOptions::default()).unwrap();
    let e = cols.read(&mut t).unwrap_err();
    assert_eq!(at(&e), (1, "stamp_s".into()));
}

#[test]
fn csv_pose_and_enu_columns() {
    let path = format!("{DIR}/robot_localization_wheel_odom.csv");
    let mut t = CsvTable::read(&path, &CsvOptions::default()).unwrap();
    let poses = CsvPoseColumns::robot_localization().read(&mut t).unwrap();
    assert_eq!(poses.len(), 5);
    let p = &poses[0].value.pose;
    assert!((p.x() - 8.251562792367952).abs() < 1e-12);
    // qz = -0.1359940102210928, qw = 0.9907096593775521 → yaw = 2 atan2(qz, qw)
    let yaw = 2.0 * (-0.1359940102210928_f64).atan2(0.9907096593775521);
    assert!((p.theta() - yaw).abs() < 1e-12);
    let mut t = CsvTable::parse(
        "# local frame\nt_ms;e;n\n1000;1.5;-2.0\n",
        "enu.csv",
        &CsvOptions {
            delimiter: ';',
            comment: Some('#'),
            on_error: OnError::Fail,
            header: None,
        },
    )
    .unwrap();
    let cols = CsvEnuColumns {
        stamp: "t_ms".into(),
        stamp_scale: 1e-3,
        east: "e".into(),
        north: "n".into(),
        up: None,
    };
    let v = cols.read(&mut t).unwrap();
    assert_eq!((v[0].stamp, v[0].line), (1.0, 3));
    assert_eq!(v[0].value.enu, nalgebra::Vector3::new(1.5, -2.0, 0.0));
}

#[test]
fn victoria_park_gps_files() {
    let (aa3, _) =
        read_victoria_gps(format!("{DIR}/victoria_aa3_gpsx.csv"), OnError::Fail).unwrap();
    assert_eq!(aa3.len(), 5);
    assert_eq!((aa3[0].stamp, aa3[0].line), (20.967, 2));
    assert_eq!(aa3[0].value.enu.x, -67.64927093982358, "Lo_m is east");
    assert_eq!(aa3[0].value.enu.y, -41.71421779374552, "La_m is north");
    let (ascii, _) = read_victoria_gps(format!("{DIR}/victoria_GPS.txt"), OnError::Fail).unwrap();
    assert_eq!(ascii.len(), 5);
    // `1.001	  0.05	 -0.08`: north 0.05, east -0.08 (column order north, east)
    assert_eq!(ascii[1].stamp, 1.001);
    assert_eq!((ascii[1].value.enu.x, ascii[1].value.enu.y), (-0.08, 0.05));
    // Malformed lines.
    let e = parse_victoria_aa3_gps("# h\n20967,1.0,2.0\n21968,x,2.0\n", "a.csv", OnError::Fail)
        .unwrap_err();
    assert_eq!(at(&e), (3, "Lo_m".into()));
    let (ok, skipped) =
        parse_victoria_aa3_gps("# h\n20967,1.0\n21968,1.0,2.0\n", "a.csv", OnError::Skip).unwrap();
    assert_eq!((ok.len(), at(&skipped[0])), (1, (2, "row".into())));
}

#[test]
fn carmen_clf_flaser() {
    let log = read_carmen(format!("{DIR}/mit-csail.clf"), &CarmenOptions::default()).unwrap();
    assert_eq!(log.records.len(), 2);
    let CarmenRecord::Laser {
        line,
        scan,
        laser_pose,
        robot_pose,
    } = &log.records[0]
    else {
        panic!()
    };
    assert_eq!(*line, 4);
    assert_eq!(scan.len(), 361);
    assert_eq!(scan.ranges[0], 1.40);
    assert!((scan.stamp - 1_134_864_629.895_182).abs() < 1e-6);
    assert!((scan.angle_min + PI / 2.0).abs() < 1e-15);
    assert!((scan.angle_increment - PI / 360.0).abs() < 1e-15);
    assert!((scan.angle(360) - PI / 2.0).abs() < 1e-12);
    let rp = robot_pose.unwrap();
    assert_eq!((rp.x(), rp.y()), (576.536523, 0.106594));
    assert!((rp.theta() + 2.255213).abs() < 1e-12);
    assert_eq!(laser_pose.unwrap(), rp);
    // 81.91 = no return: dropped from the points
    let n_valid = scan.ranges.iter().filter(|r| **r < 81.0).count();
    assert_eq!(scan.points().len(), n_valid);
    assert!(n_valid < 361);
}

#[test]
fn carmen_odom_and_robotlaser_lines() {
    let text = "# comment\nPARAM robot_length 0.5\nODOM 1.5 -2.0 0.25 0.3 0.01 0.0 100.5 host 0.1\nROBOTLASER1 0 -1.5707963 3.1415927 0.0174533 50.0 0.01 0 3 1.0 2.0 60.0 0 0.1 0.2 0.3 0.0 0.0 0.3 0.0 0.0 0.5 0.5 1000000 101.0 host 0.2\n";
    let log = parse_clf(text, "x.clf", &CarmenOptions::default()).unwrap();
    assert_eq!(log.records.len(), 2);
    let CarmenRecord::Odom {
        stamp,
        line,
        odometry,
    } = &log.records[0]
    else {
        panic!()
    };
    assert_eq!((*stamp, *line), (100.5, 3));
    assert_eq!(
        (odometry.pose.x(), odometry.tv, odometry.rv),
        (1.5, Some(0.3), Some(0.01))
    );
    let CarmenRecord::Laser {
        scan, laser_pose, ..
    } = &log.records[1]
    else {
        panic!()
    };
    assert_eq!((scan.stamp, scan.len(), scan.range_max), (101.0, 3, 50.0));
    assert_eq!(scan.points().len(), 2, "60 m ≥ max range 50 m is dropped");
    assert_eq!(laser_pose.unwrap().x(), 0.1);
    // Malformed: a bad range token names the beam; a truncated line names the missing field.
    let bad = "FLASER 3 1.0 zz 1.0 0 0 0 0 0 0 5.0 host 0.1\n";
    let e = parse_clf(bad, "b.clf", &CarmenOptions::default()).unwrap_err();
    assert_eq!(at(&e), (1, "range[2]".into()));
    assert!(
        e.to_string().starts_with("b.clf:1: field `range[2]`"),
        "{e}"
    );
    let e = parse_clf("\nODOM 1 2 3 4 5\n", "c.clf", &CarmenOptions::default()).unwrap_err();
    assert_eq!(at(&e), (2, "accel".into()));
    let e = parse_clf(
        "ODOM 1 2 3 4 5 6 7 h 8 9\n",
        "d.clf",
        &CarmenOptions::default(),
    )
    .unwrap_err();
    assert_eq!(at(&e), (1, "after logger_timestamp".into()));
}

#[test]
fn carmen_intel_text_conversions() {
    let odom = read_carmen(format!("{DIR}/intel.odom.txt"), &CarmenOptions::default()).unwrap();
    assert_eq!(odom.records.len(), 5);
    assert_eq!(odom.records[0].line(), 3);
    assert!((odom.records[0].stamp() - 976_052_857.337_284).abs() < 1e-6);
    let scans = read_carmen(format!("{DIR}/intel.scans.txt"), &CarmenOptions::default()).unwrap();
    assert_eq!(scans.records.len(), 2);
    let CarmenRecord::Laser { scan, .. } = &scans.records[0] else {
        panic!()
    };
    assert_eq!((scan.len(), scan.ranges[0]), (180, 1.07));
    assert!((scan.angle_increment - PI / 179.0).abs() < 1e-15);
    // Too few ranges for n; skip policy keeps going.
    let skip = CarmenOptions {
        on_error: OnError::Skip,
        ..CarmenOptions::default()
    };
    let log = parse_scans_txt("1.0 3 1 2\n2.0 2 1 2\n", "s.txt", &skip).unwrap();
    assert_eq!(log.records.len(), 1);
    assert_eq!(at(&log.skipped[0]), (1, "range[3]".into()));
    let e = parse_odom_txt("1.0 0 0 0 0\n", "o.txt", &CarmenOptions::default()).unwrap_err();
    assert_eq!(at(&e), (1, "rv".into()));
}

#[test]
fn kitti_poses_through_core_trajectory() {
    let t = read_kitti(
        format!("{DIR}/kitti_poses.txt"),
        &KittiStamps::Index {
            start: 0.0,
            period: 0.1,
        },
    )
    .unwrap();
    assert_eq!(t.len(), 3);
    assert!((t.stamps[2] - 0.2).abs() < 1e-12);
    assert!((t.poses[1].translation().x - 0.5).abs() < 1e-12);
    let dir = std::env::temp_dir().join(format!("estimate_kitti_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 q 0 0 1 0\n").unwrap();
    let e = read_kitti(
        &bad,
        &KittiStamps::Index {
            start: 0.0,
            period: 1.0,
        },
    )
    .unwrap_err();
    assert_eq!(e.line(), Some(2));
    assert_eq!(e.field(), Some("ty"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn laser_scan_points_drop_invalid_ranges() {
    let scan = LaserScan {
        stamp: 0.0,
        angle_min: -PI / 2.0,
        angle_increment: PI / 2.0,
        range_min: 0.1,
        range_max: 10.0,
        ranges: vec![1.0, 2.0, f64::NAN, 0.05, 10.0, 3.0],
    };
    let p = scan.points();
    assert_eq!(p.len(), 3);
    assert!((p[0] - nalgebra::Point2::new(0.0, -1.0)).norm() < 1e-12);
    assert!((p[1] - nalgebra::Point2::new(2.0, 0.0)).norm() < 1e-12);
    // beam 5 at -π/2 + 5π/2 = 2π → along +x
    assert!((p[2] - nalgebra::Point2::new(3.0, 0.0)).norm() < 1e-12);
}
