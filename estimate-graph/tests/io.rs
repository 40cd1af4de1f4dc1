//! g2o/TORO reading and writing: round trips, TORO's information order, typed errors with lines.
#![allow(clippy::unwrap_used)]

use estimate_graph::io::{self, FilePose, GraphIoError};
use estimate_graph::{FactorGraph, Initialization, LmParams, levenberg_marquardt};
use nalgebra::{Matrix6, UnitQuaternion, Vector6};

const SE2_TEXT: &str = "\
# a comment
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.5 -0.25 0.3
EDGE_SE2 0 1 1.5 -0.25 0.3 100 1 2 200 3 300
FIX 0
";

#[test]
fn se2_round_trip_is_exact() {
    let a = io::parse(SE2_TEXT, "a.g2o").unwrap();
    assert_eq!(a.vertices.len(), 2);
    assert_eq!(a.edges.len(), 1);
    assert!(a.fixed.contains(&0));
    let info = &a.edges[0].information;
    // upper-triangular rows: I11 I12 I13 I22 I23 I33
    assert_eq!(info[(0, 1)], 1.0);
    assert_eq!(info[(1, 0)], 1.0);
    assert_eq!(info[(0, 2)], 2.0);
    assert_eq!(info[(1, 2)], 3.0);
    assert_eq!(info[(2, 2)], 300.0);
    let text = io::format_g2o(&a);
    let b = io::parse(&text, "b.g2o").unwrap();
    assert_eq!(
        a.vertices.iter().map(|v| v.pose).collect::<Vec<_>>(),
        b.vertices.iter().map(|v| v.pose).collect::<Vec<_>>()
    );
    assert_eq!(a.edges[0].information, b.edges[0].information);
    assert_eq!(a.edges[0].measurement, b.edges[0].measurement);
    assert_eq!(a.fixed, b.fixed);
}

#[test]
fn se3_file_round_trip_is_exact() {
    let a = io::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/g2o/tinyGrid3D.g2o"
    ))
    .unwrap();
    assert_eq!(a.vertices.len(), 9);
    assert_eq!(a.edges.len(), 11);
    assert!(a.unknown.is_empty());
    let dir = std::env::temp_dir().join(format!("estimate-graph-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("out.g2o");
    io::write_g2o(&path, &a).unwrap();
    let b = io::read(&path).unwrap();
    for (x, y) in a.vertices.iter().zip(&b.vertices) {
        assert_eq!(x.id, y.id);
        assert_eq!(x.pose, y.pose);
    }
    for (x, y) in a.edges.iter().zip(&b.edges) {
        assert_eq!((x.from, x.to), (y.from, y.to));
        assert_eq!(x.measurement, y.measurement);
        assert_eq!(x.information, y.information);
    }
    // no temporary file is left behind
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_dataset_parses_without_unknown_lines() {
    for name in [
        "intel",
        "MIT",
        "CSAIL",
        "manhattan",
        "kitti_05",
        "sphere2500",
        "parking-garage",
        "smallGrid3D",
        "tinyGrid3D",
    ] {
        let f = io::read(format!(
            "{}/../data/g2o/{name}.g2o",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        assert!(f.unknown.is_empty(), "{name}: {:?}", f.unknown);
        assert!(!f.edges.is_empty());
    }
}

#[test]
fn toro_information_order_is_xx_xy_yy_tt_xt_yt() {
    let f = io::parse(
        "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 11 12 22 33 13 23\n",
        "t.graph",
    )
    .unwrap();
    let m = &f.edges[0].information;
    assert_eq!(m[(0, 0)], 11.0);
    assert_eq!(m[(0, 1)], 12.0);
    assert_eq!(m[(1, 1)], 22.0);
    assert_eq!(m[(2, 2)], 33.0);
    assert_eq!(m[(0, 2)], 13.0);
    assert_eq!(m[(2, 0)], 13.0);
    assert_eq!(m[(1, 2)], 23.0);
    assert_eq!(
        f.vertices[1].pose,
        FilePose::Se2 {
            x: 1.0,
            y: 0.0,
            theta: 0.0
        }
    );
}

#[test]
fn unknown_tags_are_counted_and_warned() {
    let f = io::parse(
        "VERTEX_XY 3 1 2\nVERTEX_XY 4 1 2\nEDGE_SE2_XY 0 3 1 1 1 0 1\nVERTEX_SE2 0 0 0 0\n",
        "u.g2o",
    )
    .unwrap();
    assert_eq!(f.unknown.get("VERTEX_XY"), Some(&2));
    assert_eq!(f.unknown.get("EDGE_SE2_XY"), Some(&1));
    assert_eq!(f.warnings.len(), 2);
    assert_eq!(f.vertices.len(), 1);
}

#[test]
fn edges_without_vertices_are_valid() {
    let f = io::parse("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n", "e.g2o").unwrap();
    assert!(f.vertices.is_empty());
    assert_eq!(f.pose_dim(), Some(3));
}

fn parse_error(text: &str) -> (usize, String, String, String) {
    match io::parse(text, "bad.g2o").unwrap_err() {
        GraphIoError::Parse {
            file,
            line,
            field,
            expected,
            found,
        } => {
            assert_eq!(file, "bad.g2o");
            (line, field, expected, found)
        }
        other => panic!("expected a parse error, got {other}"),
    }
}

#[test]
fn malformed_lines_name_line_and_field() {
    let (line, field, _, found) = parse_error("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 zero 0\n");
    assert_eq!((line, field.as_str(), found.as_str()), (2, "y", "zero"));
    let (line, field, _, found) = parse_error("\n\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0\n");
    assert_eq!(
        (line, field.as_str(), found.as_str()),
        (3, "I_33", "end of line")
    );
    let (line, field, ..) = parse_error("EDGE_SE2 0 -1 1 0 0 1 0 0 1 0 1\n");
    assert_eq!((line, field.as_str()), (1, "id2"));
    let (line, field, ..) = parse_error("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1 7\n");
    assert_eq!((line, field.as_str()), (1, "end of line"));
    let (line, field, ..) = parse_error("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 2\n");
    assert_eq!((line, field.as_str()), (1, "qw"));
    let (_, field, ..) = parse_error("VERTEX_SE2 0 0 0 inf\n");
    assert_eq!(field, "theta");
}

#[test]
fn bad_information_is_a_typed_error_with_line() {
    for (text, needle) in [
        (
            "VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 nan 0 1\n",
            "non-finite",
        ),
        (
            "VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 -1\n",
            "not positive definite",
        ),
        (
            "VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n",
            "not positive definite",
        ),
    ] {
        match io::parse(text, "info.g2o").unwrap_err() {
            GraphIoError::Information { line, reason, .. } => {
                assert_eq!(line, 2);
                assert!(reason.contains(needle), "{reason}");
            }
            other => panic!("expected an information error, got {other}"),
        }
    }
}

#[test]
fn duplicates_and_mixed_dimensions_are_rejected() {
    assert!(matches!(
        io::parse("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n", "d.g2o"),
        Err(GraphIoError::Inconsistent { line: 2, .. })
    ));
    assert!(matches!(
        io::parse(
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE3:QUAT 1 0 0 0 0 0 0 1\n",
            "m.g2o"
        ),
        Err(GraphIoError::Inconsistent { line: 2, .. })
    ));
}

#[test]
fn missing_file_is_an_io_error() {
    assert!(matches!(
        io::read("/nonexistent/x.g2o"),
        Err(GraphIoError::Io { .. })
    ));
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("estimate-graph-io-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn assert_same_graph(a: &io::PoseGraphFile, b: &io::PoseGraphFile) {
    assert_eq!(a.vertices.len(), b.vertices.len());
    assert_eq!(a.edges.len(), b.edges.len());
    for (x, y) in a.vertices.iter().zip(&b.vertices) {
        assert_eq!((x.id, x.pose), (y.id, y.pose));
    }
    for (x, y) in a.edges.iter().zip(&b.edges) {
        assert_eq!((x.from, x.to), (y.from, y.to));
        assert_eq!(x.measurement, y.measurement);
        assert_eq!(x.information, y.information);
    }
    assert_eq!(a.fixed, b.fixed);
}

#[test]
fn toro_round_trip_of_a_dataset_is_exact() {
    let g2o = io::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/g2o/intel.g2o"
    ))
    .unwrap();
    let dir = temp_dir("toro");
    let path = dir.join("intel.graph");
    io::write(&path, &g2o).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("VERTEX2 0 "), "{}", &text[..40]);
    assert!(!text.contains("VERTEX_SE2") && !text.contains("EDGE_SE2"));
    let toro = io::read(&path).unwrap();
    assert_same_graph(&g2o, &toro);
    // read -> write -> read -> write: the same text, digit for digit
    let path2 = dir.join("again.graph");
    io::write_toro(&path2, &toro).unwrap();
    assert_eq!(text, std::fs::read_to_string(&path2).unwrap());
    // and the optimised-style values (full f64 precision) survive too
    let mut fine = g2o.clone();
    for v in &mut fine.vertices {
        if let FilePose::Se2 { x, theta, .. } = &mut v.pose {
            *x += 1.0 / 3.0;
            *theta = (*theta + std::f64::consts::FRAC_1_SQRT_2).sin();
        }
    }
    fine.fixed.insert(5);
    let back = io::parse(&io::format_toro(&fine).unwrap(), "fine.graph").unwrap();
    assert_same_graph(&fine, &back);
    let leftovers = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(leftovers, 2, "temporary files left behind");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn toro_writes_information_as_xx_xy_yy_tt_xt_yt() {
    let text = "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 11 2 22 33 3 4\n";
    let f = io::parse(text, "t.graph").unwrap();
    let written = io::format_toro(&f).unwrap();
    let edge = written.lines().nth(2).unwrap();
    assert_eq!(
        edge, "EDGE2 0 1 1.0 0.0 0.0 11.0 2.0 22.0 33.0 3.0 4.0",
        "{written}"
    );
    // the same graph as g2o has the (x, y, θ) upper triangle: xx xy xt yy yt tt
    let g2o = io::format_g2o(&f);
    assert!(
        g2o.contains("EDGE_SE2 0 1 1.0 0.0 0.0 11.0 2.0 3.0 22.0 4.0 33.0"),
        "{g2o}"
    );
}

#[test]
fn write_picks_the_format_by_extension_and_rejects_others() {
    let f = io::parse(SE2_TEXT, "a.g2o").unwrap();
    let dir = temp_dir("ext");
    io::write(dir.join("a.g2o"), &f).unwrap();
    io::write(dir.join("a.toro"), &f).unwrap();
    let g2o = std::fs::read_to_string(dir.join("a.g2o")).unwrap();
    let toro = std::fs::read_to_string(dir.join("a.toro")).unwrap();
    assert!(g2o.starts_with("VERTEX_SE2 0 "));
    assert!(toro.starts_with("VERTEX2 0 "));
    assert_same_graph(
        &io::parse(&g2o, "g").unwrap(),
        &io::parse(&toro, "t").unwrap(),
    );
    let err = io::write(dir.join("a.txt"), &f).unwrap_err();
    assert!(matches!(err, GraphIoError::Unsupported { .. }), "{err}");
    assert!(err.to_string().contains("a.txt") && err.to_string().contains(".graph"));
    // an SE(3) graph is written as TORO 3D
    let se3 = io::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/g2o/tinyGrid3D.g2o"
    ))
    .unwrap();
    io::write(dir.join("b.toro"), &se3).unwrap();
    let toro3 = std::fs::read_to_string(dir.join("b.toro")).unwrap();
    assert!(toro3.starts_with("VERTEX3 0 "), "{}", &toro3[..40]);
    assert!(toro3.contains("\nEDGE3 0 1 "));
    // a pose at gimbal lock cannot be TORO; the existing file is left as it was
    let mut locked = se3.clone();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    locked.vertices[3].pose = FilePose::Se3 {
        translation: [0.0; 3],
        // pitch = π/2 exactly
        quaternion_xyzw: [0.0, h, 0.0, h],
    };
    let err = io::write(dir.join("a.toro"), &locked).unwrap_err();
    assert!(matches!(err, GraphIoError::Unsupported { .. }), "{err}");
    assert!(err.to_string().contains("pitch"), "{err}");
    assert_eq!(toro, std::fs::read_to_string(dir.join("a.toro")).unwrap());
    // a directory that does not exist is an I/O error naming the path
    let missing = dir.join("no/such/dir/x.graph");
    let err = io::write(&missing, &f).unwrap_err();
    assert!(matches!(err, GraphIoError::Io { .. }), "{err}");
    assert!(err.to_string().contains("x.graph"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The rotation of a file quaternion (normalised), for comparisons up to the quaternion's sign.
fn rotation_of(pose: &FilePose) -> (nalgebra::Vector3<f64>, nalgebra::Matrix3<f64>) {
    let FilePose::Se3 {
        translation: t,
        quaternion_xyzw: q,
    } = *pose
    else {
        panic!("not an SE(3) pose: {pose:?}");
    };
    let unit = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    (
        nalgebra::Vector3::from(t),
        unit.to_rotation_matrix().into_inner(),
    )
}

#[test]
fn toro_3d_round_trip_of_3d_datasets_keeps_poses_and_costs() {
    let dir = temp_dir("toro3d");
    for name in ["tinyGrid3D", "smallGrid3D"] {
        let g2o = io::read(format!(
            "{}/../data/g2o/{name}.g2o",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        let path = dir.join(format!("{name}.graph"));
        io::write(&path, &g2o).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("VERTEX3 0 "), "{}", &text[..40]);
        assert!(!text.contains("VERTEX_SE3") && !text.contains("EDGE_SE3"));
        let toro = io::read(&path).unwrap();
        assert!(toro.unknown.is_empty(), "{:?}", toro.unknown);
        assert_eq!(g2o.vertices.len(), toro.vertices.len());
        assert_eq!(g2o.edges.len(), toro.edges.len());
        for (a, b) in g2o.vertices.iter().zip(&toro.vertices) {
            assert_eq!(a.id, b.id);
            let ((ta, ra), (tb, rb)) = (rotation_of(&a.pose), rotation_of(&b.pose));
            assert_eq!(ta, tb, "{name}: vertex {}", a.id);
            assert!((ra - rb).amax() < 1e-14, "{name}: vertex {}", a.id);
        }
        for (a, b) in g2o.edges.iter().zip(&toro.edges) {
            assert_eq!((a.from, a.to), (b.from, b.to));
            let ((ta, ra), (tb, rb)) = (rotation_of(&a.measurement), rotation_of(&b.measurement));
            assert_eq!(ta, tb);
            assert!((ra - rb).amax() < 1e-14);
            let scale = a.information.amax();
            assert!(
                (&a.information - &b.information).amax() < 1e-12 * scale,
                "{name}: edge {} -> {}: {} vs {}",
                a.from,
                a.to,
                a.information,
                b.information
            );
        }
        // the same cost at the file's vertices, and the same optimum
        let mut ga = FactorGraph::from_file(&g2o, Initialization::Vertices).unwrap();
        let mut gb = FactorGraph::from_file(&toro, Initialization::Vertices).unwrap();
        let (ca, cb) = (ga.cost().unwrap(), gb.cost().unwrap());
        assert!((ca - cb).abs() <= 1e-9 * ca, "{name}: {ca} vs {cb}");
        let ra = levenberg_marquardt(&mut ga, &LmParams::default()).unwrap();
        let rb = levenberg_marquardt(&mut gb, &LmParams::default()).unwrap();
        assert!(
            (ra.final_cost - rb.final_cost).abs() <= 1e-9 * ra.final_cost,
            "{name}: {} vs {}",
            ra.final_cost,
            rb.final_cost
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn toro_3d_information_weighs_the_roll_pitch_yaw_parameters() {
    // Vertex 0 at the identity, vertex 1 at the measurement's parameters plus δ: to second order
    // the cost is ½ δᵀ Ω_file δ when Ω_file is over (x, y, z, roll, pitch, yaw) and the angles
    // are TORO's R = Rz(yaw) Ry(pitch) Rx(roll).
    let p = Vector6::new(1.0, -2.0, 0.5, 0.4, -0.7, 2.5);
    let a = Matrix6::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 - 2.0);
    let info =
        a.transpose() * a + Matrix6::from_diagonal(&Vector6::new(1.0, 2.0, 3.0, 40.0, 50.0, 60.0));
    let mut upper = String::new();
    for r in 0..6 {
        for c in r..6 {
            upper.push_str(&format!(" {:?}", info[(r, c)]));
        }
    }
    let line = |v: &Vector6<f64>| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for (k, dir) in [
        Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        Vector6::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
        Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        Vector6::new(0.3, -0.2, 0.5, 0.7, -0.4, 0.9),
    ]
    .iter()
    .enumerate()
    {
        let delta = dir * 1e-4;
        let text = format!(
            "VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 {}\nEDGE3 0 1 {}{upper}\nFIX 0\n",
            line(&(p + delta)),
            line(&p)
        );
        let file = io::parse(&text, "t.graph").unwrap();
        let graph = FactorGraph::from_file(&file, Initialization::Vertices).unwrap();
        let cost = graph.cost().unwrap();
        let expected = 0.5 * (delta.transpose() * info * delta)[(0, 0)];
        assert!(
            (cost - expected).abs() < 1e-3 * expected,
            "direction {k}: cost {cost} vs ½ δᵀΩδ = {expected}"
        );
    }
}

#[test]
fn malformed_toro_3d_lines_are_errors_with_lines() {
    let ok_vertex = "VERTEX3 0 0 0 0 0 0 0\nVERTEX3 1 1 0 0 0 0 0\n";
    // the identity's 21 upper-triangular entries, row by row
    let id: Vec<&str> = (0..6)
        .flat_map(|r| (r..6).map(move |c| if r == c { "1" } else { "0" }))
        .collect();
    assert_eq!(id.len(), 21);
    let all = id.join(" ");
    let but_last = id[..20].join(" ");
    let negative = format!("-1 {}", id[1..].join(" "));
    let cases = [
        ("VERTEX3 2 1 2 3 0.1 0.2".to_owned(), "yaw"),
        ("VERTEX3 x 1 2 3 0.1 0.2 0.3".to_owned(), "id"),
        ("VERTEX3 2 1 2 3 0.1 nan 0.3".to_owned(), "pitch"),
        ("EDGE3 0 1 1 0 0 0 0 0 1 0 0".to_owned(), "I_14"),
        (format!("EDGE3 0 1 1 0 0 0 0 0 {but_last} x"), "I_66"),
        (format!("EDGE3 0 1 1 0 0 0 0 0 {but_last}"), "I_66"),
        (
            format!("EDGE3 0 1 1 0 0 0 1.5707963267948966 0 {all}"),
            "pitch",
        ),
        (format!("EDGE3 0 1 1 0 0 0 0 0 {all} 7"), "end of line"),
    ];
    for (bad, field) in &cases {
        let text = format!("{ok_vertex}{bad}\n");
        let err = io::parse(&text, "m.graph").unwrap_err();
        match &err {
            GraphIoError::Parse { line, field: f, .. } => {
                assert_eq!(*line, 3, "{bad}: {err}");
                assert_eq!(f, field, "{bad}: {err}");
            }
            other => panic!("{bad}: expected a parse error, got {other}"),
        }
        assert!(err.to_string().starts_with("m.graph:3:"), "{err}");
    }
    // the same lines well formed are read
    let good = io::parse(
        &format!("{ok_vertex}EDGE3 0 1 1 0 0 0 0 0 {all}\n"),
        "m.graph",
    )
    .unwrap();
    assert_eq!(good.edges[0].information, nalgebra::DMatrix::identity(6, 6));
    // an information matrix that is not positive definite names the line
    let err = io::parse(
        &format!("{ok_vertex}EDGE3 0 1 1 0 0 0 0 0 {negative}\n"),
        "m.graph",
    )
    .unwrap_err();
    assert!(
        matches!(err, GraphIoError::Information { line: 3, .. }),
        "{err}"
    );
    assert!(err.to_string().starts_with("m.graph:3:"), "{err}");
}
