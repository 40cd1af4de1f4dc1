//! The Kümmerle et al. (2009) relation error on hand-made trajectories with known errors.
#![allow(clippy::unwrap_used)]

use estimate_core::Trajectory;
use estimate_core::metrics::{parse_relations, relation_errors};
use estimate_manifold::{LieGroup, SE3, SO3, nalgebra::Vector3};

fn planar(x: f64, y: f64, yaw: f64) -> SE3 {
    SE3::from_parts(SO3::from_rpy(0.0, 0.0, yaw), Vector3::new(x, y, 0.0))
}

fn truth() -> Trajectory {
    let mut t = Trajectory::default();
    for i in 0..20 {
        let s = f64::from(i);
        t.push(s * 0.2, planar(s * 0.5, (s * 0.3).sin(), 0.1 * s))
            .unwrap();
    }
    t
}

fn relations_text(truth: &Trajectory, pairs: &[(usize, usize)]) -> String {
    let mut text = String::from("# t1 t2 x y z roll pitch yaw\n");
    for &(i, j) in pairs {
        let d = truth.poses[i].between(&truth.poses[j]);
        let (roll, pitch, yaw) = d.rotation().quaternion().euler_angles();
        let t = d.translation();
        text.push_str(&format!(
            "{:.9} {:.9} {:.17} {:.17} {:.17} {:.17} {:.17} {:.17}\n",
            truth.stamps[i], truth.stamps[j], t.x, t.y, t.z, roll, pitch, yaw
        ));
    }
    text
}

#[test]
fn the_truth_has_zero_relation_error() {
    let truth = truth();
    let text = relations_text(&truth, &[(0, 1), (3, 9), (5, 19)]);
    let rel = parse_relations(&text, "hand.relations").unwrap();
    let s = relation_errors(&truth, &rel).unwrap();
    assert_eq!(s.relations_used, 3);
    assert!(s.trans_mean < 1e-12 && s.rot_mean_deg < 1e-9, "{s:?}");
}

#[test]
fn a_known_perturbation_gives_its_error() {
    let truth = truth();
    let text = relations_text(&truth, &[(2, 3), (4, 5)]);
    let rel = parse_relations(&text, "hand.relations").unwrap();
    // Move pose 3 by 0.1 m along its own x axis and rotate pose 5 by 2 degrees about z: the
    // relation (2,3) then has translational error 0.1 m, (4,5) rotational error 2 degrees.
    let mut est = truth.clone();
    est.poses[3] = est.poses[3].compose(&planar(0.1, 0.0, 0.0));
    est.poses[5] = est.poses[5].compose(&planar(0.0, 0.0, 2f64.to_radians()));
    let s = relation_errors(&est, &rel).unwrap();
    assert!((s.trans_mean - 0.05).abs() < 1e-12, "{s:?}");
    assert!((s.trans_std - 0.05).abs() < 1e-12, "{s:?}");
    assert!((s.rot_mean_deg - 1.0).abs() < 1e-9, "{s:?}");
    assert!((s.rot_sq_mean_deg2 - 2.0).abs() < 1e-8, "{s:?}");
}

#[test]
fn relations_without_poses_are_skipped_and_none_is_an_error() {
    let truth = truth();
    let rel = parse_relations("0.0 0.2 1 0 0 0 0 0\n100 101 1 0 0 0 0 0\n", "r").unwrap();
    let s = relation_errors(&truth, &rel).unwrap();
    assert_eq!((s.relations_used, s.relations_skipped), (1, 1));
    let none = parse_relations("100 101 1 0 0 0 0 0\n", "r").unwrap();
    assert!(relation_errors(&truth, &none).is_err());
}

#[test]
fn malformed_lines_name_line_and_field() {
    let err = parse_relations("0 1 0 0 0 0 0 0\n0 1 0 nan 0 0 0 0\n", "bad.relations")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.relations:2") && err.contains('y'),
        "{err}"
    );
    let err = parse_relations("0 1 0 0\n", "bad.relations")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.relations:1") && err.contains("8 numbers"),
        "{err}"
    );
}
