//! The `csv`, `nmea` and `carmen` source plugins on the committed excerpts.
#![allow(clippy::unwrap_used)]

use estimate_core::{BuildContext, Source, SourceConfig};
use estimate_sensors::gnss::{GnssFix, PositionEnu};
use estimate_sensors::laser::LaserScan;
use estimate_sensors::readers::OdometryPose;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/readers");

fn source(json: &str) -> Box<dyn Source> {
    let cfg: Box<dyn SourceConfig> = serde_json::from_str(json).unwrap();
    cfg.build(&BuildContext::in_dir(DIR, "<test>")).unwrap()
}

fn drain(
    mut s: Box<dyn Source>,
) -> Vec<Result<estimate_core::Measurement, estimate_core::SourceError>> {
    std::iter::from_fn(|| s.next_measurement()).collect()
}

#[test]
fn csv_source_gnss_and_enu() {
    let s = source(
        r#"{"type":"csv","path":"robot_localization_gps_fix.csv","channel":"gps",
            "payload":{"kind":"gnss","stamp":"stamp_s","lat":"latitude_deg","lon":"longitude_deg","alt":"altitude_m",
                       "var_east":"var_east_m2","var_north":"var_north_m2","var_up":"var_up_m2"}}"#,
    );
    let ms: Vec<_> = drain(s).into_iter().map(Result::unwrap).collect();
    assert_eq!(ms.len(), 5);
    assert_eq!(ms[0].channel, "gps");
    assert!(
        ms[0]
            .origin
            .to_string()
            .ends_with("robot_localization_gps_fix.csv:2")
    );
    assert_eq!(ms[0].payload_as::<GnssFix>().unwrap().lat, 42.375812);
    // Victoria Park aa3: header only in a comment, so the columns are named in config.
    let s = source(
        r##"{"type":"csv","path":"victoria_aa3_gpsx.csv","channel":"gps","comment":"#","header":["t_ms","east","north"],
            "payload":{"kind":"enu","stamp":"t_ms","stamp_scale":0.001,"east":"east","north":"north"}}"##,
    );
    let ms: Vec<_> = drain(s).into_iter().map(Result::unwrap).collect();
    assert_eq!(ms.len(), 5);
    assert_eq!(ms[0].stamp, 20.967);
    assert_eq!(
        ms[0].payload_as::<PositionEnu>().unwrap().enu.x,
        -67.64927093982358
    );
    // Unknown column → a parse error naming it.
    let s = source(
        r#"{"type":"csv","path":"robot_localization_gps_fix.csv","channel":"gps",
            "payload":{"kind":"gnss","stamp":"time","lat":"latitude_deg","lon":"longitude_deg"}}"#,
    );
    let e = drain(s).remove(0).unwrap_err();
    assert!(e.to_string().contains("field `time`"), "{e}");
    // Missing file → config error on `path`.
    let cfg: Box<dyn SourceConfig> = serde_json::from_str(
        r#"{"type":"csv","path":"nope.csv","channel":"g","payload":{"kind":"enu","stamp":"t","east":"e","north":"n"}}"#,
    )
    .unwrap();
    let e = cfg
        .build(&BuildContext::in_dir(DIR, "<test>"))
        .err()
        .unwrap();
    assert!(e.to_string().contains("path"), "{e}");
}

#[test]
fn nmea_source_policies() {
    let ms = drain(source(r#"{"type":"nmea","path":"nmea_good.nmea"}"#));
    assert_eq!(ms.len(), 5);
    let m = ms[4].as_ref().unwrap();
    assert_eq!((m.stamp, m.channel.as_str()), (4.0, "gnss"));
    let first = drain(source(r#"{"type":"nmea","path":"nmea_bad.nmea"}"#)).remove(0);
    let e = first.unwrap_err();
    assert!(
        e.to_string().contains("nmea_bad.nmea:2") && e.to_string().contains("checksum"),
        "{e}"
    );
    let ms = drain(source(
        r#"{"type":"nmea","path":"nmea_bad.nmea","on_error":"skip"}"#,
    ));
    assert_eq!(ms.len(), 2);
    assert!(ms.iter().all(Result::is_ok));
}

#[test]
fn carmen_source_laser_and_odometry() {
    let ms: Vec<_> = drain(source(
        r#"{"type":"carmen","path":"mit-csail.clf","laser_odometry":true}"#,
    ))
    .into_iter()
    .map(Result::unwrap)
    .collect();
    assert_eq!(ms.len(), 4);
    assert_eq!(ms[0].channel, "odom");
    assert!(ms[0].payload_as::<OdometryPose>().is_some());
    assert_eq!(ms[1].channel, "laser");
    assert_eq!(ms[1].payload_as::<LaserScan>().unwrap().len(), 361);
    let ms = drain(source(r#"{"type":"carmen","path":"intel.odom.txt"}"#));
    assert_eq!(ms.len(), 5);
    let cfg: Box<dyn SourceConfig> =
        serde_json::from_str(r#"{"type":"carmen","path":"intel.odom.txt","max_range":-1.0}"#)
            .unwrap();
    assert!(cfg.build(&BuildContext::in_dir(DIR, "<t>")).is_err());
}
