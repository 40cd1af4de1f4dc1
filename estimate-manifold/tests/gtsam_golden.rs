//! Golden-value tests against GTSAM.
//!
//! `tests/data/gtsam_golden.json` holds GTSAM's raw outputs (see `tests/data/README.md` for the
//! version and how it was generated) for `Rot2`, `Pose2`, `Rot3` and `Pose3`: `Expmap`, `Logmap`,
//! `AdjointMap`, `compose`, `between`, and `ExpmapDerivative` / `LogmapDerivative` (GTSAM's right
//! Jacobian `J_r(ξ)` and its inverse) on a few hundred inputs per group, including the
//! near-singular rotation angles `0, 1e-12, 1e-9, 1e-6, π − 1e-6, π − 1e-9` and exactly `π`.
//!
//! Every value must match to `1e-9`, absolute for entries of magnitude `≤ 1` and relative beyond.
//!
//! # Conventions converted here (and only here)
//!
//! * `Rot2`, `Pose2` and `Rot3` tangents are the same as ours (`θ`; `(x, y, θ)`; `ω`).
//! * `Pose3`: GTSAM's tangent is `(ω, v)`, rotation first; ours is `ξ = [ρ; φ] = [v; ω]`. With
//!   `P = [[0, I₃], [I₃, 0]]` (its own inverse) `ξ_ours = P ξ_gtsam`, and every `6 × 6` matrix
//!   acting on tangents converts as `M_ours = P M_gtsam P` (the adjoint, `J_r`, `J_r⁻¹`).
//! * Group elements are compared as matrices (homogeneous for `Pose2`/`Pose3`), row-major in the
//!   file.
//!
//! # Where the expected value is not GTSAM's
//!
//! The generator recomputes every `Expmap`, `Logmap` and Jacobian at 50 digits with mpmath. Where
//! GTSAM's own value is off by more than `1e-11` the file also carries that `reference` value and
//! it is used instead: this is GTSAM's `Pose2` at `|θ| ∈ {1e-9, 1e-6}`, whose `Expmap`, `Logmap`
//! and Jacobians lose up to ~`1e-6` to cancellation (e.g. `Pose2::Logmap` at `θ = 1e-9`,
//! `t = (3, −4)` returns `x = 3.00000025` where the true value is `3 − 2e-9`).
//!
//! # Cases checked differently
//!
//! Elements whose rotation angle is exactly `π` (`at_pi` in the file) have two equally valid
//! logarithms, `ξ` and its twin with the rotation part negated (and, for the rigid motions, a
//! different translation part `V(φ)⁻¹ t`). There the test asks only that our `Log` has rotation
//! angle `π` and that `Exp(Log X) = X`, and for `Rot2`/`Rot3` that it equals GTSAM's up to sign.
//! At `π − 1e-9` the logarithm is unique and must match GTSAM's exactly.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::sync::OnceLock;

use estimate_manifold::nalgebra::{Matrix3, SMatrix, SVector, Vector1, Vector3};
use estimate_manifold::{LieGroup, SE2, SE3, SO2, SO3};
use serde_json::Value;

/// The comparison tolerance: absolute below magnitude 1, relative above.
const TOL: f64 = 1e-9;

fn data() -> &'static Value {
    static DATA: OnceLock<Value> = OnceLock::new();
    DATA.get_or_init(|| serde_json::from_str(include_str!("data/gtsam_golden.json")).unwrap())
}

fn group(name: &str) -> &'static Value {
    let g = &data()["groups"][name];
    assert!(g.is_object(), "group {name} missing from gtsam_golden.json");
    g
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array of floats, got {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn entries<'a>(g: &'a Value, section: &str) -> &'a [Value] {
    let list = g[section].as_array().unwrap();
    assert!(!list.is_empty(), "no {section} entries");
    list
}

/// Row-major flattening of an nalgebra matrix (which is stored column-major).
fn row_major<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<f64> {
    m.transpose().iter().copied().collect()
}

fn from_row_major<const R: usize, const C: usize>(v: &[f64]) -> SMatrix<f64, R, C> {
    assert_eq!(v.len(), R * C, "matrix of the wrong size in the file");
    SMatrix::from_row_slice(v)
}

/// The largest per-entry error, scaled by `max(1, |want|)`.
fn max_err(got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len(), "length mismatch");
    got.iter()
        .zip(want)
        .map(|(g, w)| {
            let e = (g - w).abs() / w.abs().max(1.0);
            if e.is_nan() { f64::INFINITY } else { e }
        })
        .fold(0.0, f64::max)
}

/// The expected value of `field` in `entry`: the mpmath `reference` where the generator attached
/// one (GTSAM itself was off there), GTSAM's raw value otherwise.
fn expected(entry: &Value, field: &str) -> (Vec<f64>, bool) {
    match entry.get("reference").and_then(|r| r.get(field)) {
        Some(r) => (floats(r), true),
        None => (floats(&entry[field]), false),
    }
}

/// Collects every comparison, so one run reports all mismatches and the error budget per field.
#[derive(Default)]
struct Checker {
    failures: Vec<String>,
    /// field -> (comparisons, max error, of which against the mpmath reference)
    stats: BTreeMap<String, (usize, f64, usize)>,
}

impl Checker {
    fn compare(&mut self, field: &str, ctx: &str, got: &[f64], want: &[f64], reference: bool) {
        let err = max_err(got, want);
        let s = self.stats.entry(field.to_owned()).or_insert((0, 0.0, 0));
        s.0 += 1;
        s.1 = s.1.max(err);
        if reference {
            s.2 += 1;
        }
        if err > TOL {
            let source = if reference {
                "mpmath reference"
            } else {
                "GTSAM"
            };
            self.failures.push(format!(
                "{field} [{ctx}]: error {err:.3e}\n    ours:     {got:?}\n    expected ({source}): {want:?}"
            ));
        }
    }

    fn check(&mut self, field: &str, ctx: &str, got: &[f64], entry: &Value) {
        let (want, reference) = expected(entry, field);
        self.compare(field, ctx, got, &want, reference);
    }

    fn fail(&mut self, msg: String) {
        self.failures.push(msg);
    }

    fn finish(self, name: &str) {
        println!("{name}: field, comparisons, max scaled error, of which vs mpmath reference");
        for (field, (n, err, refs)) in &self.stats {
            println!("  {field:24} {n:4}  {err:.2e}  {refs}");
        }
        assert!(
            self.failures.is_empty(),
            "{name}: {} mismatches with GTSAM (tolerance {TOL:e}):\n{}",
            self.failures.len(),
            self.failures.join("\n")
        );
    }
}

fn ctx(entry: &Value, input: &str) -> String {
    let tag = entry["tag"].as_str().unwrap_or("pair");
    format!("{tag}; input {}", entry[input])
}

/// How one of our groups maps onto the GTSAM data of its counterpart.
struct Adapter<G, const D: usize> {
    name: &'static str,
    /// Build our element from its encoding in the file.
    element: fn(&Value) -> G,
    /// Our element as a row-major matrix (the same layout as the file's `matrix`).
    matrix: fn(&G) -> Vec<f64>,
    /// A tangent vector in GTSAM's order, as ours.
    tangent_in: fn(&[f64]) -> SVector<f64, D>,
    /// Our tangent vector, in GTSAM's order.
    tangent_out: fn(&SVector<f64, D>) -> Vec<f64>,
    /// One of our `D × D` tangent-space matrices, in GTSAM's order, row-major.
    tangent_matrix_out: fn(&SMatrix<f64, D, D>) -> Vec<f64>,
    /// The rotation angle of a tangent vector (ours).
    rotation_angle: fn(&SVector<f64, D>) -> f64,
    /// Whether the file has ExpmapDerivative/LogmapDerivative for this group.
    jacobians: bool,
    /// Whether `Log` at exactly `π` must equal GTSAM's up to sign (pure rotations).
    log_at_pi_up_to_sign: bool,
}

fn run<G: LieGroup<D>, const D: usize>(a: &Adapter<G, D>) {
    let g = group(a.name);
    let mut c = Checker::default();

    for e in entries(g, "tangent") {
        let xi_gtsam = floats(&e["xi"]);
        let xi = (a.tangent_in)(&xi_gtsam);
        let cx = ctx(e, "xi");
        c.check("Expmap", &cx, &(a.matrix)(&G::exp(&xi)), e);
        if a.jacobians {
            let jr = G::right_jacobian(&xi);
            c.check("ExpmapDerivative", &cx, &(a.tangent_matrix_out)(&jr), e);
            if !e["LogmapDerivative"].is_null() {
                let jr_inv = G::right_jacobian_inv(&xi);
                c.check("LogmapDerivative", &cx, &(a.tangent_matrix_out)(&jr_inv), e);
            }
        }
    }

    let mut at_pi_same = 0;
    let mut at_pi_other = 0;
    for e in entries(g, "elements") {
        let x = (a.element)(&e["X"]);
        let cx = ctx(e, "X");
        let x_matrix = floats(&e["X"]["matrix"]);
        // The element we built is the one GTSAM was given.
        c.compare("element", &cx, &(a.matrix)(&x), &x_matrix, false);
        c.check("AdjointMap", &cx, &(a.tangent_matrix_out)(&x.adjoint()), e);

        let log = x.log();
        let ours = (a.tangent_out)(&log);
        if e["at_pi"].as_bool().unwrap() {
            let gtsam = floats(&e["Logmap"]);
            if max_err(&ours, &gtsam) <= TOL {
                at_pi_same += 1;
                c.compare("Logmap", &cx, &ours, &gtsam, false);
                continue;
            }
            at_pi_other += 1;
            let angle = (a.rotation_angle)(&log);
            if (angle - std::f64::consts::PI).abs() > TOL {
                c.fail(format!(
                    "Logmap at pi [{cx}]: rotation angle {angle}, expected pi; ours {ours:?}, GTSAM {gtsam:?}"
                ));
            }
            c.compare(
                "Logmap at pi: Exp(Log X)",
                &cx,
                &(a.matrix)(&G::exp(&log)),
                &x_matrix,
                false,
            );
            if a.log_at_pi_up_to_sign {
                let neg: Vec<f64> = gtsam.iter().map(|v| -v).collect();
                c.compare("Logmap at pi, up to sign", &cx, &ours, &neg, false);
            }
        } else {
            c.check("Logmap", &cx, &ours, e);
        }
    }
    println!(
        "{}: Log at exactly pi equal to GTSAM's {at_pi_same}, the other branch {at_pi_other}",
        a.name
    );

    for e in entries(g, "pairs") {
        let xa = (a.element)(&e["A"]);
        let xb = (a.element)(&e["B"]);
        let cx = format!("A {}, B {}", e["A"], e["B"]);
        c.check("compose", &cx, &(a.matrix)(&xa.compose(&xb)), e);
        c.check("between", &cx, &(a.matrix)(&xa.between(&xb)), e);
    }

    c.finish(a.name);
}

fn se3_from_matrix(v: &Value) -> SE3 {
    let m = from_row_major::<4, 4>(&floats(&v["matrix"]));
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let t: Vector3<f64> = m.fixed_view::<3, 1>(0, 3).into_owned();
    SE3::from_parts(SO3::try_from_matrix(&r).unwrap(), t)
}

/// `P ξ` with `P = [[0, I], [I, 0]]`: swaps the two 3-blocks of a 6-vector.
fn swap_halves(v: &[f64]) -> SVector<f64, 6> {
    assert_eq!(v.len(), 6);
    SVector::<f64, 6>::from_iterator(v[3..].iter().chain(&v[..3]).copied())
}

/// `P M P` for a `6 × 6` matrix: `[[A, B], [C, D]] ↦ [[D, C], [B, A]]`.
fn swap_blocks(m: &SMatrix<f64, 6, 6>) -> SMatrix<f64, 6, 6> {
    let mut p = SMatrix::<f64, 6, 6>::zeros();
    p.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
    p.fixed_view_mut::<3, 3>(3, 0).fill_with_identity();
    p * m * p
}

#[test]
fn rot2_matches_gtsam() {
    run(&Adapter::<SO2, 1> {
        name: "Rot2",
        element: |v| SO2::from_angle(v["theta"].as_f64().unwrap()),
        matrix: |x| row_major(&x.to_matrix()),
        tangent_in: |v| Vector1::new(v[0]),
        tangent_out: |v| vec![v[0]],
        tangent_matrix_out: row_major,
        rotation_angle: |v| v[0].abs(),
        jacobians: false,
        log_at_pi_up_to_sign: true,
    });
}

#[test]
fn pose2_matches_gtsam() {
    run(&Adapter::<SE2, 3> {
        name: "Pose2",
        element: |v| {
            let p = floats(&v["xyt"]);
            SE2::new(p[0], p[1], p[2])
        },
        matrix: |x| row_major(&x.to_matrix()),
        tangent_in: Vector3::from_row_slice,
        tangent_out: |v| v.iter().copied().collect(),
        tangent_matrix_out: row_major,
        rotation_angle: |v| v[2].abs(),
        jacobians: true,
        log_at_pi_up_to_sign: false,
    });
}

#[test]
fn rot3_matches_gtsam() {
    run(&Adapter::<SO3, 3> {
        name: "Rot3",
        element: |v| SO3::try_from_matrix(&from_row_major(&floats(&v["matrix"]))).unwrap(),
        matrix: |x| row_major(&x.matrix()),
        tangent_in: Vector3::from_row_slice,
        tangent_out: |v| v.iter().copied().collect(),
        tangent_matrix_out: row_major,
        rotation_angle: |v| v.norm(),
        jacobians: true,
        log_at_pi_up_to_sign: true,
    });
}

#[test]
fn pose3_matches_gtsam() {
    // GTSAM's Pose3 tangent is (ω, v); ours is (ρ, φ) = (v, ω). See the module docs.
    run(&Adapter::<SE3, 6> {
        name: "Pose3",
        element: se3_from_matrix,
        matrix: |x| row_major(&x.to_matrix()),
        tangent_in: swap_halves,
        tangent_out: |v| swap_halves(v.as_slice()).iter().copied().collect(),
        tangent_matrix_out: |m| row_major(&swap_blocks(m)),
        rotation_angle: |v| v.fixed_rows::<3>(3).norm(),
        jacobians: true,
        log_at_pi_up_to_sign: false,
    });
}

/// The conversions themselves, checked on one hand-made case, so a wrong permutation cannot hide
/// behind a wrong implementation.
#[test]
fn pose3_conversion_is_the_documented_permutation() {
    let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    assert_eq!(swap_halves(&v).as_slice(), &[4.0, 5.0, 6.0, 1.0, 2.0, 3.0]);
    let m = SMatrix::<f64, 6, 6>::from_fn(|r, c| (10 * r + c) as f64);
    let s = swap_blocks(&m);
    for r in 0..6 {
        for c in 0..6 {
            assert_eq!(s[(r, c)], m[((r + 3) % 6, (c + 3) % 6)]);
        }
    }
    // Our SE3 adjoint in (ρ, φ) is [[R, t^ R], [0, R]]; GTSAM's in (ω, v) is [[R, 0], [t^ R, R]].
    let x = SE3::from_parts(
        SO3::exp(&Vector3::new(0.1, -0.2, 0.3)),
        Vector3::new(1.0, 2.0, 3.0),
    );
    let ad = x.adjoint();
    let upper_right = ad.fixed_view::<3, 3>(0, 3).norm();
    let lower_left = ad.fixed_view::<3, 3>(3, 0).norm();
    assert!(
        upper_right > 1.0 && lower_left == 0.0,
        "ours is [[R, t^R], [0, R]]: {ad}"
    );
}

#[test]
fn golden_file_is_the_documented_one() {
    let meta = &data()["meta"];
    assert!(meta["gtsam_version"].as_str().unwrap().starts_with('4'));
    assert_eq!(meta["seed"].as_u64(), Some(20_261_214));
    assert_eq!(
        data()["groups"]["Pose3"]["tangent_order"],
        serde_json::json!(["omega_x", "omega_y", "omega_z", "v_x", "v_y", "v_z"])
    );
    for name in ["Rot2", "Pose2", "Rot3", "Pose3"] {
        let g = group(name);
        let n: usize = ["tangent", "elements", "pairs"]
            .iter()
            .map(|s| entries(g, s).len())
            .sum();
        assert!(n >= 300, "{name}: only {n} cases");
    }
}
