//! Trajectory construction and files: TUM, covariance side file, KITTI, SE(2) embedding.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate_core::{KittiStamps, Trajectory, TrajectoryError};
use estimate_manifold::{LieGroup, SE2, SE3, SO3};
use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("estimate-traj-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sample(n: usize) -> Trajectory {
    let mut t = Trajectory::new();
    for k in 0..n {
        let s = k as f64;
        let q = UnitQuaternion::from_euler_angles(0.3 * s, -0.2 * s, 0.1 * s + 1.0 / 3.0);
        let p = Vector3::new(s / 7.0, -s * 1e-7, 1e5 + s / 3.0);
        t.push(
            1_600_000_000.0 + 0.05 * s,
            SE3::from_parts(SO3::from_quaternion(q), p),
        )
        .unwrap();
    }
    t
}

fn assert_close(a: &Trajectory, b: &Trajectory, tol: f64) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.poses.iter().zip(&b.poses) {
        assert!((x.translation() - y.translation()).abs().max() <= tol * 1e5);
        assert!(x.rotation().between(&y.rotation()).log().norm() <= tol);
    }
}

#[test]
fn tum_round_trip_is_exact_for_positions() {
    let dir = scratch("tum");
    let path = dir.join("a.tum");
    let t = sample(20);
    t.write_tum(&path).unwrap();
    let back = Trajectory::read_tum(&path).unwrap();
    assert_eq!(back.len(), 20);
    for (a, b) in t.stamps.iter().zip(&back.stamps) {
        assert!((a - b).abs() < 1e-6, "stamps written with ns resolution");
    }
    for (a, b) in t.poses.iter().zip(&back.poses) {
        assert_eq!(a.translation(), b.translation());
    }
    assert_close(&t, &back, 1e-15);
    assert!(back.covariances.is_none());
    assert!(!dir.join("a.tum.cov").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tum_comments_blank_lines_and_normalisation() {
    let text = "# header\n\n  \n1.0 1 2 3 0 0 0 1.0004\n# mid comment\n2.0\t1 2 3   0 0 0.70710678 0.70710678\n";
    let t = Trajectory::parse_tum(text, "x.tum").unwrap();
    assert_eq!(t.len(), 2);
    assert!((t.poses[0].rotation().quaternion().norm() - 1.0).abs() < 1e-15);
    let angle = t.poses[1].rotation().quaternion().angle();
    assert!((angle - std::f64::consts::FRAC_PI_2).abs() < 1e-7);
}

fn parse_err(text: &str) -> TrajectoryError {
    Trajectory::parse_tum(text, "bad.tum").unwrap_err()
}

#[test]
fn tum_errors_name_line_and_field() {
    match parse_err("0 0 0 0 0 0 0 1\n\n1 0 0 0 0 0 1\n") {
        TrajectoryError::Parse {
            file,
            line,
            column,
            field,
            ..
        } => {
            assert_eq!(
                (file.as_str(), line, column, field.as_str()),
                ("bad.tum", 3, 0, "fields")
            );
        }
        e => panic!("{e}"),
    }
    match parse_err("0 0 0 0 0 0 0 1\n1 0 0 zz 0 0 0 1\n") {
        TrajectoryError::Parse {
            line,
            column,
            field,
            found,
            ..
        } => {
            assert_eq!(
                (line, column, field.as_str(), found.as_str()),
                (2, 4, "z", "zz")
            );
        }
        e => panic!("{e}"),
    }
    // Infinite values are rejected like text.
    assert!(matches!(
        parse_err("0 inf 0 0 0 0 0 1\n"),
        TrajectoryError::Parse { column: 2, .. }
    ));
    // NaN stamps.
    assert!(matches!(
        parse_err("NaN 0 0 0 0 0 0 1\n"),
        TrajectoryError::Parse { column: 1, .. }
    ));
    // Quaternion far from unit.
    let e = parse_err("0 0 0 0 0 0 0 1.01\n");
    assert!(
        matches!(
            e,
            TrajectoryError::Parse {
                line: 1,
                column: 5,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("bad.tum:1"), "{e}");
    // Non-increasing stamps.
    let e = parse_err("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n");
    assert!(
        matches!(e, TrajectoryError::NonIncreasingStamp { index: 2, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("bad.tum:3"), "{e}");
    // Missing file.
    assert!(matches!(
        Trajectory::read_tum("/no/such/file.tum"),
        Err(TrajectoryError::Io { .. })
    ));
}

#[test]
fn push_rejects_bad_stamps_and_mixed_covariances() {
    let mut t = Trajectory::new();
    t.push(1.0, SE3::identity()).unwrap();
    assert!(matches!(
        t.push(1.0, SE3::identity()),
        Err(TrajectoryError::NonIncreasingStamp { .. })
    ));
    assert!(matches!(
        t.push(f64::NAN, SE3::identity()),
        Err(TrajectoryError::NonFinite { .. })
    ));
    assert!(matches!(
        t.push_with_covariance(2.0, SE3::identity(), Matrix6::identity()),
        Err(TrajectoryError::LengthMismatch { .. })
    ));
    assert_eq!(t.len(), 1);
    let mut c = Trajectory::new();
    c.push_with_covariance(0.0, SE3::identity(), Matrix6::identity())
        .unwrap();
    assert!(c.push(1.0, SE3::identity()).is_err());
    c.validate().unwrap();
    c.stamps.push(5.0);
    assert!(c.validate().is_err());
}

#[test]
fn covariance_side_file_round_trip() {
    let dir = scratch("cov");
    let path = dir.join("c.tum");
    let base = sample(5);
    let mut t = Trajectory::new();
    for (k, (s, p)) in base.stamps.iter().zip(&base.poses).enumerate() {
        let a = Matrix6::from_fn(|i, j| {
            ((i * 7 + j * 3 + k) % 5) as f64 * 0.1 + if i == j { 1.0 } else { 0.0 }
        });
        t.push_with_covariance(*s, *p, a * a.transpose() / 3.0)
            .unwrap();
    }
    t.write_tum(&path).unwrap();
    let cov_text = std::fs::read_to_string(dir.join("c.tum.cov")).unwrap();
    let first = cov_text.lines().find(|l| !l.starts_with('#')).unwrap();
    assert_eq!(first.split_whitespace().count(), 22);
    let back = Trajectory::read_tum_with_covariances(&path).unwrap();
    assert_eq!(
        back.covariances.as_ref().unwrap(),
        t.covariances.as_ref().unwrap()
    );
    // Wrong count / stamp mismatch are errors.
    let mut short = Trajectory::read_tum(&path).unwrap();
    short.poses.pop();
    short.stamps.pop();
    assert!(matches!(
        short.read_covariances(dir.join("c.tum.cov")),
        Err(TrajectoryError::LengthMismatch { .. })
    ));
    let shifted = cov_text.replacen("1600000000.000000000", "1600000001.000000000", 1);
    std::fs::write(dir.join("bad.cov"), shifted).unwrap();
    let mut plain = Trajectory::read_tum(&path).unwrap();
    assert!(matches!(
        plain.read_covariances(dir.join("bad.cov")),
        Err(TrajectoryError::Parse {
            line: 2,
            column: 1,
            ..
        })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn kitti_round_trip_with_index_and_times() {
    let dir = scratch("kitti");
    let t = sample(8);
    let poses = dir.join("00.txt");
    let times = dir.join("times.txt");
    t.write_kitti(&poses, Some(&times)).unwrap();
    let line = std::fs::read_to_string(&poses).unwrap();
    assert_eq!(line.lines().next().unwrap().split_whitespace().count(), 12);
    let back = Trajectory::read_kitti(&poses, &KittiStamps::TimesFile(times.clone())).unwrap();
    assert_close(&t, &back, 1e-15);
    for (a, b) in t.stamps.iter().zip(&back.stamps) {
        assert!((a - b).abs() < 1e-6);
    }
    let idx = Trajectory::read_kitti(
        &poses,
        &KittiStamps::Index {
            start: 0.0,
            period: 0.1,
        },
    )
    .unwrap();
    assert!((idx.stamps[3] - 0.3).abs() < 1e-15);
    // Six-digit KITTI-style rotations are accepted and projected onto SO(3).
    std::fs::write(
        dir.join("low.txt"),
        "1.000000e+00 1.197625e-11 1.704638e-10 5.551115e-17 1.197625e-11 1.000000e+00 3.562503e-10 0.000000e+00 1.704638e-10 3.562503e-10 1.000000e+00 2.220446e-16\n\
         9.999978e-01 5.272628e-04 -2.066935e-03 -4.690294e-02 -5.296506e-04 9.999992e-01 -1.154865e-03 -2.839928e-02 2.066324e-03 1.155958e-03 9.999971e-01 8.586941e-01\n",
    )
    .unwrap();
    let low = Trajectory::read_kitti(
        dir.join("low.txt"),
        &KittiStamps::Index {
            start: 0.0,
            period: 0.1,
        },
    )
    .unwrap();
    let r = low.poses[1].rotation().matrix();
    assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-14);
    // A non-rotation and a short times file are errors.
    std::fs::write(dir.join("bad.txt"), "2 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    assert!(matches!(
        Trajectory::read_kitti(
            dir.join("bad.txt"),
            &KittiStamps::Index {
                start: 0.0,
                period: 1.0
            }
        ),
        Err(TrajectoryError::Parse { line: 1, .. })
    ));
    std::fs::write(dir.join("t2.txt"), "0.0\n0.1\n").unwrap();
    assert!(matches!(
        Trajectory::read_kitti(&poses, &KittiStamps::TimesFile(dir.join("t2.txt"))),
        Err(TrajectoryError::LengthMismatch { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn from_se2_embeds_poses_and_covariances() {
    let stamps = [0.0, 0.5];
    let poses = [SE2::new(1.0, 2.0, 0.3), SE2::new(-1.0, 0.5, -2.0)];
    let c = Matrix3::new(1.0, 0.1, 0.2, 0.1, 2.0, 0.3, 0.2, 0.3, 3.0);
    let t = Trajectory::from_se2(&stamps, &poses, Some(&[c, c])).unwrap();
    let p = &t.poses[1];
    assert_eq!(p.translation(), Vector3::new(-1.0, 0.5, 0.0));
    let (_, _, yaw) = p.rotation().quaternion().euler_angles();
    assert!((yaw + 2.0).abs() < 1e-15);
    // The SE(3) log of an embedded pose is the SE(2) log at (ρx, ρy, φz).
    let l3 = t.poses[0].between(&t.poses[1]).log();
    let l2 = poses[0].between(&poses[1]).log();
    for (a, b) in [(0, 0), (1, 1), (5, 2)] {
        assert!((l3[a] - l2[b]).abs() < 1e-12);
    }
    assert!(l3[2].abs() < 1e-15 && l3[3].abs() < 1e-15 && l3[4].abs() < 1e-15);
    let c6 = &t.covariances.as_ref().unwrap()[0];
    assert_eq!(c6[(0, 0)], 1.0);
    assert_eq!(c6[(1, 5)], 0.3);
    assert_eq!(c6[(5, 0)], 0.2);
    assert_eq!(c6[(5, 5)], 3.0);
    assert_eq!(c6[(2, 2)], 0.0);
    assert!(Trajectory::from_se2(&[0.0], &poses, None).is_err());
}

#[test]
fn failed_write_keeps_the_previous_file() {
    let dir = scratch("keep");
    let path = dir.join("t.tum");
    std::fs::write(&path, "previous\n").unwrap();
    // A trajectory with covariances but none for a pose cannot write its side file; the TUM file is
    // written first, so use the covariance writer directly to check nothing is clobbered.
    let t = sample(3);
    assert!(t.write_covariances(dir.join("t.tum.cov")).is_err());
    assert!(!dir.join("t.tum.cov").exists());
    // Writing into a missing directory fails and leaves nothing behind.
    assert!(matches!(
        t.write_tum(dir.join("missing/t.tum")),
        Err(TrajectoryError::Output(_))
    ));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "previous\n");
    std::fs::remove_dir_all(&dir).unwrap();
}
