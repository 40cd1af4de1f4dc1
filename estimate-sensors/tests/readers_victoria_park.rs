//! The `victoria_park` source on the full committed log (`data/victoria_park/aa3_mat_as_csv`) and
//! on small hand-written files: time base, ordering, the encoder-to-axle-centre speed conversion,
//! the split of odometry at GPS stamps, withholding and file:line errors.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use estimate_core::{BuildContext, Measurement, Source, SourceConfig, SourceError};
use estimate_sensors::gnss::PositionEnu;
use estimate_sensors::odometry::ackermann::AckermannReading;
use estimate_sensors::readers::OnError;
use estimate_sensors::readers::victoria_park::{VehicleGeometry, parse_victoria_dr};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/victoria_park/aa3_mat_as_csv")
}

fn source_in(dir: &std::path::Path, json: &str) -> Box<dyn Source> {
    let cfg: Box<dyn SourceConfig> = serde_json::from_str(json).unwrap();
    cfg.build(&BuildContext::in_dir(dir, "<test>")).unwrap()
}

fn drain(mut s: Box<dyn Source>) -> Vec<Result<Measurement, SourceError>> {
    std::iter::from_fn(|| s.next_measurement()).collect()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("estimate-vp-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn centre_speed_matches_the_acfr_model() {
    let g = VehicleGeometry::default();
    assert_eq!(g.centre_speed(3.0, 0.0), Some(3.0));
    // Left turn: the rear-left (inner) wheel is slower than the axle centre.
    let a: f64 = 0.3;
    let vc = g.centre_speed(3.0, a).unwrap();
    assert!((vc - 3.0 / (1.0 - a.tan() * 0.76 / 2.83)).abs() < 1e-12);
    assert!(vc > 3.0);
    assert!(g.centre_speed(3.0, -a).unwrap() < 3.0);
    // Consistency with the bicycle model: v_e = v_c − ω H, ω = v_c tan α / L.
    let w = vc * a.tan() / 2.83;
    assert!((vc - w * 0.76 - 3.0).abs() < 1e-12);
    assert_eq!(g.centre_speed(1.0, 1.4), None);
}

#[test]
fn full_log_is_time_ordered_with_every_fix_on_an_odometry_state() {
    let s = source_in(
        &data_dir(),
        r#"{"type":"victoria_park","dr":"aa3_dr.csv","gps":"aa3_gpsx.csv"}"#,
    );
    let ms: Vec<Measurement> = drain(s).into_iter().map(Result::unwrap).collect();
    let odo: Vec<&Measurement> = ms.iter().filter(|m| m.channel == "odometry").collect();
    let gps: Vec<&Measurement> = ms.iter().filter(|m| m.channel == "gps").collect();
    // 61 945 DR rows + one split per fix that falls strictly between DR samples; the first fix
    // (before the first DR sample) is dropped.
    assert_eq!(gps.len(), 4466 - 1);
    assert!(odo.len() >= 61_945 && odo.len() <= 61_945 + gps.len());
    // Time base: seconds since the first fix (20 967 ms) — the ACFR ASCII clock.
    assert!((odo[0].stamp - 0.973).abs() < 1e-12);
    assert_eq!(odo[0].payload_as::<AckermannReading>().unwrap().dt, 0.0);
    assert!((gps[0].stamp - 1.001).abs() < 1e-12);
    assert!((ms.last().unwrap().stamp - (1_570_540.0 - 20_967.0) * 1e-3).abs() < 1e-9);
    // Order: stamps never decrease; at an equal stamp odometry comes first.
    for w in ms.windows(2) {
        assert!(w[1].stamp >= w[0].stamp);
        if w[1].stamp == w[0].stamp {
            assert_eq!(w[0].channel, "odometry");
            assert_eq!(w[1].channel, "gps");
        }
    }
    for (i, m) in ms.iter().enumerate().skip(1) {
        if m.channel == "gps" {
            let prev = &ms[i - 1];
            assert_eq!(prev.channel, "odometry", "fix at {} s", m.stamp);
            assert_eq!(prev.stamp, m.stamp);
        }
    }
    // The dt of the readings add up to the DR span.
    let total: f64 = odo
        .iter()
        .map(|m| m.payload_as::<AckermannReading>().unwrap().dt)
        .sum();
    assert!((total - 1548.6).abs() < 1e-6, "{total}");
    // Distance travelled by the axle centre: ~3.6 km (26 min at ≈ 2.3 m/s).
    let dist: f64 = odo
        .iter()
        .map(|m| {
            let r = m.payload_as::<AckermannReading>().unwrap();
            r.speed.abs() * r.dt
        })
        .sum();
    assert!(dist > 3000.0 && dist < 4500.0, "{dist}");
    // GPS relative to the first fix; origin line numbers point into the file.
    let p = gps[0].payload_as::<PositionEnu>().unwrap();
    assert!(p.enu.xy().norm() < 1.0);
    assert!(gps[0].origin.to_string().ends_with("aa3_gpsx.csv:3"));
}

#[test]
fn withhold_and_until() {
    let s = source_in(
        &data_dir(),
        r#"{"type":"victoria_park","dr":"aa3_dr.csv","gps":"aa3_gpsx.csv",
            "until":120.0,"withhold":[[30.0,40.0]],"gps_origin":"file"}"#,
    );
    let ms: Vec<Measurement> = drain(s).into_iter().map(Result::unwrap).collect();
    assert!(ms.last().unwrap().stamp <= 120.0);
    assert!(ms.last().unwrap().stamp > 119.9);
    let withheld: Vec<&Measurement> = ms.iter().filter(|m| m.channel == "gps_withheld").collect();
    // 30 fixes of aa3_gpsx.csv fall in [30 s, 40 s] (a 3 s gap inside).
    assert_eq!(withheld.len(), 30);
    assert!(withheld.iter().all(|m| (30.0..=40.0).contains(&m.stamp)));
    assert!(
        ms.iter()
            .filter(|m| m.channel == "gps")
            .all(|m| !(30.0..=40.0).contains(&m.stamp))
    );
    let first = ms.iter().find(|m| m.channel == "gps").unwrap();
    let p = first.payload_as::<PositionEnu>().unwrap();
    assert!((p.enu.x - -67.73098493758533).abs() < 1e-12);
}

#[test]
fn split_at_gps_is_an_exact_split_of_the_zero_order_hold() {
    let dir = temp_dir("split");
    std::fs::write(
        dir.join("dr.csv"),
        "# time_ms,speed_mps,steering_rad\n1000,2.0,0.0\n1025,4.0,0.1\n1050,4.0,0.1\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("gps.csv"),
        "# timeGps_ms,Lo_m,La_m\n900,10.0,20.0\n1010,11.0,21.0\n1050,12.0,22.0\n",
    )
    .unwrap();
    let s = source_in(
        &dir,
        r#"{"type":"victoria_park","dr":"dr.csv","gps":"gps.csv","encoder_offset":0.0}"#,
    );
    let ms: Vec<Measurement> = drain(s).into_iter().map(Result::unwrap).collect();
    let summary: Vec<(String, f64)> = ms
        .iter()
        .map(|m| (m.channel.clone(), (m.stamp * 1e3).round()))
        .collect();
    let expect = [
        ("odometry", 100.0),
        ("odometry", 110.0),
        ("gps", 110.0),
        ("odometry", 125.0),
        ("odometry", 150.0),
        ("gps", 150.0),
    ];
    assert_eq!(summary.len(), expect.len(), "{summary:?}");
    for ((c, t), (ec, et)) in summary.iter().zip(expect) {
        assert_eq!((c.as_str(), *t), (ec, et));
    }
    let r: Vec<AckermannReading> = ms
        .iter()
        .filter_map(|m| m.payload_as::<AckermannReading>().copied())
        .collect();
    // The 1000→1025 interval (held 2.0 m/s) is split at the fix at 1010 ms.
    assert!((r[1].dt - 0.010).abs() < 1e-12 && r[1].speed == 2.0);
    assert!((r[2].dt - 0.015).abs() < 1e-12 && r[2].speed == 2.0);
    assert!((r[3].dt - 0.025).abs() < 1e-12 && r[3].speed == 4.0 && r[3].steering == 0.1);
    // GPS relative to the first fix (900 ms, before the DR log, dropped but still the origin).
    let p = ms[2].payload_as::<PositionEnu>().unwrap();
    assert!((p.enu.x - 1.0).abs() < 1e-12 && (p.enu.y - 1.0).abs() < 1e-12);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn malformed_rows_name_file_and_line() {
    let dir = temp_dir("bad");
    std::fs::write(
        dir.join("dr.csv"),
        "# time_ms,speed_mps,steering_rad\n1000,2.0,0.0\n1025,fast,0.1\n",
    )
    .unwrap();
    std::fs::write(dir.join("gps.csv"), "# h\n1000,1,2\n990,1,2\n").unwrap();
    let s = source_in(
        &dir,
        r#"{"type":"victoria_park","dr":"dr.csv","gps":"gps.csv"}"#,
    );
    let err = drain(s).into_iter().find_map(Result::err).unwrap();
    let msg = err.to_string();
    assert!(
        msg.contains("dr.csv:3") && msg.contains("speed_mps"),
        "{msg}"
    );

    std::fs::write(
        dir.join("dr.csv"),
        "# time_ms,speed_mps,steering_rad\n1000,2.0,0.0\n",
    )
    .unwrap();
    let s = source_in(
        &dir,
        r#"{"type":"victoria_park","dr":"dr.csv","gps":"gps.csv"}"#,
    );
    let msg = drain(s)
        .into_iter()
        .find_map(Result::err)
        .unwrap()
        .to_string();
    assert!(
        msg.contains("gps.csv:3") && msg.contains("timeGps_ms"),
        "{msg}"
    );

    // Parse-level: skip mode keeps going.
    let (rows, skipped) =
        parse_victoria_dr("1000,1,0\n1025,x,0\n1050,1,0\n", "dr.csv", OnError::Skip).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(skipped[0].line(), Some(2));

    // Config errors name the field.
    let cfg: Box<dyn SourceConfig> =
        serde_json::from_str(r#"{"type":"victoria_park","dr":"nope.csv","gps":"gps.csv"}"#)
            .unwrap();
    let msg = cfg
        .build(&BuildContext::in_dir(&dir, "p.toml"))
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("dr") && msg.contains("nope.csv"), "{msg}");
    let cfg: Box<dyn SourceConfig> = serde_json::from_str(
        r#"{"type":"victoria_park","dr":"dr.csv","gps":"gps.csv","withhold":[[5.0,1.0]]}"#,
    )
    .unwrap();
    let msg = cfg
        .build(&BuildContext::in_dir(&dir, "p.toml"))
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("withhold[0]"), "{msg}");
    std::fs::remove_dir_all(&dir).ok();
}
