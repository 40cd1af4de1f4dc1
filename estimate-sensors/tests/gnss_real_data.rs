//! End-to-end checks on real data: the Husky GPS log of robot_localization (read with the CSV
//! reader) — its haversine path length (Bakirci eqs. 35-37) against the 396 m quoted in the
//! data's PROVENANCE, and against the exact ENU path length. Also the exactness of the
//! Gauss-Markov whitening: the chained factors' cost equals ½ eᵀ Σ⁻¹ e of the AR(1) covariance.
//! The real-data test reads /work/shared/data when present and is skipped otherwise.
#![allow(clippy::unwrap_used)]

use estimate_core::{BuildContext, SensorConfig, SensorContext, Timeline, Values};
use estimate_manifold::SE2;
use estimate_sensors::geodesy::{EnuFrame, haversine_distance};
use estimate_sensors::gnss::PositionEnu;
use estimate_sensors::readers::csv::{CsvGnssColumns, CsvOptions, CsvTable};
use nalgebra::{DMatrix, DVector, Vector3};

#[test]
fn husky_gps_path_length() {
    let path = "/work/shared/data/robot_localization/test1_husky_imu_odom_gps/gps_fix.csv";
    if !std::path::Path::new(path).exists() {
        eprintln!("skipped: {path} not present");
        return;
    }
    let mut t = CsvTable::read(path, &CsvOptions::default()).unwrap();
    let fixes = CsvGnssColumns::robot_localization().read(&mut t).unwrap();
    assert_eq!(fixes.len(), 989);
    let g: Vec<_> = fixes.iter().map(|f| f.value.geodetic()).collect();
    let hav: f64 = g.windows(2).map(|w| haversine_distance(&w[0], &w[1])).sum();
    let frame = EnuFrame::new(g[0]);
    let enu: Vec<Vector3<f64>> = g.iter().map(|p| frame.to_enu(p)).collect();
    let horiz: f64 = enu.windows(2).map(|w| (w[1] - w[0]).xy().norm()).sum();
    eprintln!("Husky GPS path: haversine {hav:.2} m, ENU horizontal {horiz:.2} m");
    assert!((hav - 396.0).abs() < 4.0, "{hav}");
    // Over a few hundred metres the sphere and the ellipsoid agree to ~1e-4 here.
    assert!((hav / horiz - 1.0).abs() < 1e-3, "{hav} vs {horiz}");
}

#[test]
fn gauss_markov_chain_cost_equals_ar1_likelihood() {
    let (sigma, tau) = (0.4, 30.0);
    let cfg: Box<dyn SensorConfig> = serde_json::from_str(&format!(
        r#"{{"type":"gnss","id":"g","noise":{{"kind":"gauss_markov","sigma":{sigma},"tau":{tau}}}}}"#
    ))
    .unwrap();
    let mut s = cfg.build(&BuildContext::default()).unwrap();
    let stamps = [0.0, 1.0, 3.5, 4.0, 12.0, 40.0];
    let errs_e = [0.3, -0.1, 0.25, 0.2, -0.5, 0.1];
    let errs_n = [-0.2, 0.05, 0.4, 0.35, 0.0, -0.3];
    let mut timeline = Timeline::new();
    let empty = Values::new();
    let mut values = Values::new();
    let mut factors = Vec::new();
    for (k, &t) in stamps.iter().enumerate() {
        let p = PositionEnu {
            enu: Vector3::new(errs_e[k], errs_n[k], 0.0),
            covariance: None,
        };
        let m = estimate_core::Measurement::new(t, "g", estimate_core::Origin::new("m", k + 1), p);
        let mut ctx = SensorContext::new(&mut timeline, &empty);
        let out = s.process(&m, &mut ctx).unwrap();
        values.insert(out.initial[0].0, SE2::new(0.0, 0.0, 0.0));
        factors.extend(out.factors);
    }
    let cost: f64 = factors.iter().map(|f| f.error(&values).unwrap()).sum();
    // ½ eᵀ Σ⁻¹ e per axis with Σ_ij = σ² e^{−|t_i − t_j|/τ}.
    let n = stamps.len();
    let sig = DMatrix::from_fn(n, n, |i, j| {
        sigma * sigma * (-(stamps[i] - stamps[j]).abs() / tau).exp()
    });
    let inv = sig.try_inverse().unwrap();
    let quad = |e: &[f64]| {
        let v = DVector::from_column_slice(e);
        0.5 * (v.transpose() * &inv * v)[(0, 0)]
    };
    let expect = quad(&errs_e) + quad(&errs_n);
    assert!(
        (cost - expect).abs() < 1e-9 * expect.max(1.0),
        "{cost} vs {expect}"
    );
}
