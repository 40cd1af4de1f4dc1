//! Writing a [`SimulatedDataset`] in the formats the readers read, every file atomically
//! ([`estimate_core::write_atomic`]), plus a `manifest.json` naming each file, its format, its
//! channel and the reader that reads it.
//!
//! | payload | files |
//! |---|---|
//! | truth | `truth.tum` (TUM, [`Trajectory::read_tum`]); team scenarios also `truth_robot<i>.tum` per robot |
//! | team odometry, inter-robot | one `measurements.csv` for all their channels, in the format of [`multi_robot::files`](crate::multi_robot::files) ([`read_measurements`](crate::multi_robot::read_measurements)) |
//! | wheel readings | `<channel>.csv`: `stamp_s,right_m,left_m` ([`CsvTable`](crate::readers::csv::CsvTable)) |
//! | odometry poses | `<channel>.csv`: `stamp_s,x_m,y_m,theta_rad,tv_mps,rv_radps` ([`CsvPoseColumns`](crate::readers::csv::CsvPoseColumns)), and `ODOM` lines of `carmen.clf` |
//! | GNSS | `<channel>.nmea` (GGA + RMC with checksums, [`read_nmea`](crate::nmea::read_nmea)); `<channel>_enu.csv`: `stamp_s,east_m,north_m,up_m` ([`CsvEnuColumns`](crate::readers::csv::CsvEnuColumns)); `<channel>_fix.csv` in the robot_localization `gps_fix.csv` layout ([`parse_robot_localization_gps`](crate::readers::gps_files::parse_robot_localization_gps)) |
//! | INS | `<channel>.csv`: `stamp_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad` ([`CsvPoseColumns`](crate::readers::csv::CsvPoseColumns) with `theta = "yaw_rad"`) |
//! | IMU | `<channel>.csv`: `stamp_s,gyro_{x,y,z}_radps,accel_{x,y,z}_mps2` ([`CsvImuColumns`](crate::imu::CsvImuColumns)) |
//! | heading | `<channel>.csv`: `stamp_s,heading_rad` in the sensor's convention ([`CsvHeadingColumns`](crate::heading::CsvHeadingColumns)) |
//! | Ackermann | `<channel>.csv`: `stamp_s,speed_mps,steering_rad,dt_s` ([`CsvAckermannColumns`](crate::odometry::ackermann::CsvAckermannColumns)) |
//! | laser | `FLASER` lines of `carmen.clf` (181 beams over 180°, the reader's convention) or `ROBOTLASER1` for other geometries ([`read_carmen`](crate::readers::carmen::read_carmen)); no return is written as the scan's `range_max` |
//!
//! Numbers are written with Rust's shortest round-trip formatting, so the CSV and TUM values
//! read back exactly (stamps in TUM with 9 decimals); NMEA has its own fixed precision
//! (`hhmmss.ss`, minutes with 8 decimals ≈ 0.02 mm, altitude with 3).

use std::collections::BTreeMap;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use estimate_core::{OutputError, Trajectory, write_atomic};
use serde::{Deserialize, Serialize};

use super::dataset::{GnssSample, SimPayload, SimRecord, SimulatedDataset};
use crate::laser::LaserScan;
use crate::readers::OdometryPose;

/// One written file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ManifestFile {
    /// File name, relative to the output directory.
    pub path: String,
    /// Format (`tum`, `csv`, `nmea`, `carmen`).
    pub format: String,
    /// The channel(s) it holds (empty for the truth).
    pub channels: Vec<String>,
    /// What is in it and which reader reads it.
    pub content: String,
    /// Number of records (lines of data).
    pub records: usize,
}

/// The `manifest.json` of a written dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The scenario's `type`.
    pub scenario: String,
    /// The seed.
    pub seed: u64,
    /// The RNG (algorithm and crate) and how streams are assigned.
    pub rng: String,
    /// The crate version that wrote it.
    pub generator: String,
    /// The datum of the ENU frame `[lat_deg, lon_deg, alt_m]`, when a GNSS is simulated.
    pub datum: Option<[f64; 3]>,
    /// Duration of the truth [s].
    pub duration: f64,
    /// The files, in writing order.
    pub files: Vec<ManifestFile>,
}

/// Why a dataset could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteDatasetError {
    /// The output directory could not be created.
    #[error("cannot create the output directory `{}`: {source}", .path.display())]
    Directory {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// A file could not be written (files already written stay complete).
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The truth could not be written.
    #[error("truth.tum: {0}")]
    Truth(String),
}

/// The UTC date and time of day of stamp 0 in the NMEA files: 2007-10-29 12:00:00 (IROS 2007).
const NMEA_DATE: &str = "291007";
const NMEA_START_OF_DAY: f64 = 12.0 * 3600.0;

fn csv_file<'a>(
    dir: &Path,
    name: &str,
    header: &str,
    rows: impl Iterator<Item = &'a SimRecord>,
    row: impl Fn(&SimRecord, &mut dyn Write) -> io::Result<bool>,
) -> Result<usize, OutputError> {
    let mut count = 0;
    write_atomic(dir.join(name), |w| {
        writeln!(w, "{header}")?;
        for r in rows {
            if row(r, w)? {
                count += 1;
            }
        }
        Ok(())
    })?;
    Ok(count)
}

/// A channel written as `<channel>.csv`: the header, then a row `stamp,fields` for each record
/// whose payload `fields` formats (`None` for any other payload). Returns the file name and the
/// row count.
fn channel_csv(
    dir: &Path,
    channel: &str,
    recs: &[&SimRecord],
    header: &str,
    fields: impl Fn(&SimPayload) -> Option<String>,
) -> Result<(String, usize), OutputError> {
    let name = format!("{channel}.csv");
    let n = csv_file(dir, &name, header, recs.iter().copied(), |r, w| {
        let Some(f) = fields(&r.payload) else {
            return Ok(false);
        };
        writeln!(w, "{},{f}", r.stamp)?;
        Ok(true)
    })?;
    Ok((name, n))
}

/// The NMEA checksum: XOR of the bytes between `$` and `*`, as two upper-case hex digits.
pub fn nmea_checksum(body: &str) -> String {
    format!("{:02X}", crate::nmea::checksum(body))
}

fn nmea_angle(value: f64, deg_digits: usize, pos: char, neg: char) -> String {
    let hemi = if value < 0.0 { neg } else { pos };
    let a = value.abs();
    let mut deg = a.floor();
    let mut min = (a - deg) * 60.0;
    if format!("{min:.8}").starts_with("60") {
        deg += 1.0;
        min = 0.0;
    }
    format!("{deg:0deg_digits$}{min:011.8},{hemi}", deg = deg as u32)
}

fn nmea_time(stamp: f64) -> String {
    let t = NMEA_START_OF_DAY + stamp;
    let h = (t / 3600.0).floor();
    let m = ((t - 3600.0 * h) / 60.0).floor();
    let s = t - 3600.0 * h - 60.0 * m;
    format!("{:02}{:02}{s:05.2}", h as u32, m as u32)
}

fn sentence(body: &str) -> String {
    format!("${body}*{}", nmea_checksum(body))
}

/// The GGA and RMC sentences of one fix (DGPS quality 2, 10 satellites, HDOP 0.9, geoid
/// separation 0, so the altitude field is the ellipsoidal height).
pub fn nmea_sentences(stamp: f64, g: &GnssSample) -> [String; 2] {
    let time = nmea_time(stamp);
    let lat = nmea_angle(g.fix.lat, 2, 'N', 'S');
    let lon = nmea_angle(g.fix.lon, 3, 'E', 'W');
    [
        sentence(&format!(
            "GPGGA,{time},{lat},{lon},2,10,0.9,{:.3},M,0.0,M,,",
            g.fix.alt
        )),
        sentence(&format!("GPRMC,{time},A,{lat},{lon},,,{NMEA_DATE},,,D")),
    ]
}

fn clf_odom(w: &mut dyn Write, stamp: f64, o: &OdometryPose) -> io::Result<()> {
    writeln!(
        w,
        "ODOM {} {} {} {} {} 0 {stamp} simulate {stamp}",
        o.pose.x(),
        o.pose.y(),
        o.pose.theta(),
        o.tv.unwrap_or(0.0),
        o.rv.unwrap_or(0.0),
    )
}

fn ranges_text(scan: &LaserScan) -> String {
    scan.ranges
        .iter()
        .map(|r| {
            if scan.is_valid(*r) {
                r.to_string()
            } else {
                scan.range_max.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn clf_laser(w: &mut dyn Write, scan: &LaserScan, robot: &OdometryPose) -> io::Result<()> {
    let n = scan.ranges.len();
    let p = &robot.pose;
    let pose = format!("{} {} {}", p.x(), p.y(), p.theta());
    let t = scan.stamp;
    let flaser = n > 1
        && (scan.angle_min + std::f64::consts::FRAC_PI_2).abs() < 1e-12
        && (scan.angle_increment * (n - 1) as f64 - std::f64::consts::PI).abs() < 1e-9;
    if flaser {
        writeln!(
            w,
            "FLASER {n} {} {pose} {pose} {t} simulate {t}",
            ranges_text(scan)
        )
    } else {
        writeln!(
            w,
            "ROBOTLASER1 0 {} {} {} {} 0 0 {n} {} 0 {pose} {pose} 0 0 0 0 0 {t} simulate {t}",
            scan.angle_min,
            scan.angle_increment * n as f64,
            scan.angle_increment,
            scan.range_max,
            ranges_text(scan)
        )
    }
}

/// Writes `data` into `dir` (created if missing): the truth, one set of files per channel (see
/// the [module docs](self)) and `manifest.json`, each atomically. Returns the manifest.
///
/// # Errors
/// [`WriteDatasetError`].
pub fn write_dataset(data: &SimulatedDataset, dir: &Path) -> Result<Manifest, WriteDatasetError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteDatasetError::Directory {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    write_truth(&data.truth, dir)?;
    files.push(ManifestFile {
        path: "truth.tum".into(),
        format: "tum".into(),
        channels: Vec::new(),
        content: "ground truth, TUM `t x y z qx qy qz qw` (Trajectory::read_tum)".into(),
        records: data.truth.len(),
    });
    for (i, t) in data.truths.iter().enumerate() {
        let name = crate::multi_robot::truth_file(i);
        t.write_tum(dir.join(&name))
            .map_err(|e| WriteDatasetError::Truth(format!("{name}: {e}")))?;
        files.push(ManifestFile {
            path: name,
            format: "tum".into(),
            channels: Vec::new(),
            content: format!("ground truth of robot {i}, TUM (Trajectory::read_tum)"),
            records: t.len(),
        });
    }
    if let Some(f) = write_team(data, dir)? {
        files.push(f);
    }
    let mut by_channel: BTreeMap<String, Vec<&SimRecord>> = BTreeMap::new();
    for r in &data.records {
        by_channel.entry(r.channel.clone()).or_default().push(r);
    }
    for channel in data.channels() {
        let recs = &by_channel[&channel];
        let Some(first) = recs.first() else { continue };
        let file = |path: String, format: &str, content: &str, records| ManifestFile {
            path,
            format: format.into(),
            channels: vec![channel.clone()],
            content: content.into(),
            records,
        };
        match &first.payload {
            SimPayload::Wheels(_) => {
                let (name, n) =
                    channel_csv(dir, &channel, recs, "stamp_s,right_m,left_m", |p| match p {
                        SimPayload::Wheels(x) => Some(format!("{},{}", x.right, x.left)),
                        _ => None,
                    })?;
                files.push(file(
                    name,
                    "csv",
                    "wheel displacements since the previous row [m] (CsvTable)",
                    n,
                ));
            }
            SimPayload::OdometryPose(_) => {
                let (name, n) = channel_csv(
                    dir,
                    &channel,
                    recs,
                    "stamp_s,x_m,y_m,theta_rad,tv_mps,rv_radps",
                    |p| match p {
                        SimPayload::OdometryPose(o) => Some(format!(
                            "{},{},{},{},{}",
                            o.pose.x(),
                            o.pose.y(),
                            o.pose.theta(),
                            o.tv.unwrap_or(0.0),
                            o.rv.unwrap_or(0.0)
                        )),
                        _ => None,
                    },
                )?;
                files.push(file(
                    name,
                    "csv",
                    "dead-reckoned odometry pose (CsvPoseColumns, theta = \"theta_rad\")",
                    n,
                ));
            }
            SimPayload::Gnss(_) => {
                let name = format!("{channel}.nmea");
                let mut n = 0;
                write_atomic(dir.join(&name), |w| {
                    for r in recs {
                        if let SimPayload::Gnss(g) = &r.payload {
                            for s in nmea_sentences(r.stamp, g) {
                                writeln!(w, "{s}")?;
                            }
                            n += 1;
                        }
                    }
                    Ok(())
                })?;
                files.push(file(
                    name,
                    "nmea",
                    "GGA + RMC, checksummed, stamps from 2007-10-29 12:00:00 UTC (read_nmea)",
                    n,
                ));
                let name = format!("{channel}_enu.csv");
                let n = csv_file(
                    dir,
                    &name,
                    "stamp_s,east_m,north_m,up_m",
                    recs.iter().copied(),
                    |r, w| {
                        if let SimPayload::Gnss(g) = &r.payload {
                            writeln!(w, "{},{},{},{}", r.stamp, g.enu.x, g.enu.y, g.enu.z)?;
                            return Ok(true);
                        }
                        Ok(false)
                    },
                )?;
                files.push(file(
                    name,
                    "csv",
                    "fixes in the datum's ENU frame [m] (CsvEnuColumns)",
                    n,
                ));
                let name = format!("{channel}_fix.csv");
                let n = csv_file(
                    dir,
                    &name,
                    "stamp_s,latitude_deg,longitude_deg,altitude_m,var_east_m2,var_north_m2,var_up_m2",
                    recs.iter().copied(),
                    |r, w| {
                        if let SimPayload::Gnss(g) = &r.payload {
                            let (h, v) = (g.sigma.0 * g.sigma.0, g.sigma.1 * g.sigma.1);
                            writeln!(
                                w,
                                "{},{},{},{},{h},{h},{v}",
                                r.stamp, g.fix.lat, g.fix.lon, g.fix.alt
                            )?;
                            return Ok(true);
                        }
                        Ok(false)
                    },
                )?;
                files.push(file(name, "csv", "WGS-84 fixes with the configured variances, robot_localization gps_fix.csv layout (parse_robot_localization_gps)", n));
            }
            SimPayload::Ins(_) => {
                let (name, n) = channel_csv(
                    dir,
                    &channel,
                    recs,
                    "stamp_s,x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad",
                    |p| match p {
                        SimPayload::Ins(p) => {
                            let (x, a) = (p.position, p.attitude);
                            Some(format!("{},{},{},{},{},{}", x.x, x.y, x.z, a.x, a.y, a.z))
                        }
                        _ => None,
                    },
                )?;
                files.push(file(
                    name,
                    "csv",
                    "INS pose, Balakirsky eqs. 1-4 (CsvPoseColumns, theta = \"yaw_rad\")",
                    n,
                ));
            }
            SimPayload::Imu(_) => {
                let (name, n) = channel_csv(
                    dir,
                    &channel,
                    recs,
                    "stamp_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,accel_x_mps2,accel_y_mps2,accel_z_mps2",
                    |p| match p {
                        SimPayload::Imu(m) => {
                            let (g, a) = (m.gyro, m.accel);
                            Some(format!("{},{},{},{},{},{}", g.x, g.y, g.z, a.x, a.y, a.z))
                        }
                        _ => None,
                    },
                )?;
                files.push(file(name, "csv", "IMU samples, body rate [rad/s] and specific force [m/s²], each held until the next (CsvImuColumns)", n));
            }
            SimPayload::Heading(_) => {
                let (name, n) =
                    channel_csv(dir, &channel, recs, "stamp_s,heading_rad", |p| match p {
                        SimPayload::Heading(h) => Some(h.angle.to_string()),
                        _ => None,
                    })?;
                files.push(file(
                    name,
                    "csv",
                    "headings [rad] in the scenario's convention (CsvHeadingColumns)",
                    n,
                ));
            }
            SimPayload::Ackermann(_) => {
                let (name, n) = channel_csv(
                    dir,
                    &channel,
                    recs,
                    "stamp_s,speed_mps,steering_rad,dt_s",
                    |p| match p {
                        SimPayload::Ackermann(a) => {
                            Some(format!("{},{},{}", a.speed, a.steering, a.dt))
                        }
                        _ => None,
                    },
                )?;
                files.push(file(name, "csv", "Ackermann speed [m/s] and steering [rad] held over dt since the previous row (CsvAckermannColumns)", n));
            }
            SimPayload::Laser(_) | SimPayload::TeamOdometry(_) | SimPayload::InterRobot(_) => {}
        }
    }
    if let Some(f) = write_clf(data, dir)? {
        files.push(f);
    }
    let manifest = Manifest {
        scenario: data.scenario.clone(),
        seed: data.seed,
        rng: "ChaCha8Rng (rand_chacha 0.9), key seed_from_u64(seed), stream = sensor index + 1"
            .into(),
        generator: format!("estimate-sensors {}", env!("CARGO_PKG_VERSION")),
        datum: data.datum.map(|g| [g.lat_deg(), g.lon_deg(), g.alt]),
        duration: data.truth.stamps.last().copied().unwrap_or(0.0),
        files,
    };
    let json = serde_json::to_string_pretty(&manifest).map_err(io::Error::other);
    write_atomic(dir.join("manifest.json"), |w| {
        let text = json?;
        writeln!(w, "{text}")
    })?;
    Ok(manifest)
}

/// `measurements.csv`: the team records of every channel, in record order; `None` without any.
fn write_team(data: &SimulatedDataset, dir: &Path) -> Result<Option<ManifestFile>, OutputError> {
    use crate::multi_robot::{MEASUREMENTS_FILE, TeamRecord, files};
    let mut channels: Vec<String> = Vec::new();
    let rows: Vec<Vec<String>> = data
        .records
        .iter()
        .filter_map(|r| {
            let rec = match &r.payload {
                SimPayload::TeamOdometry(o) => TeamRecord::Odometry(*o),
                SimPayload::InterRobot(m) => TeamRecord::InterRobot(*m),
                _ => return None,
            };
            if !channels.contains(&r.channel) {
                channels.push(r.channel.clone());
            }
            Some(files::record_row(r.stamp, &rec))
        })
        .collect();
    if rows.is_empty() {
        return Ok(None);
    }
    files::write_rows(&dir.join(MEASUREMENTS_FILE), &rows)?;
    Ok(Some(ManifestFile {
        path: MEASUREMENTS_FILE.into(),
        format: "csv".into(),
        channels,
        content: "team odometry and inter-robot measurements, \
                  `stamp,step,kind,observer,target,x,y,z,qx,qy,qz,qw,distance` \
                  (multi_robot::read_measurements)"
            .into(),
        records: rows.len(),
    }))
}

fn write_truth(truth: &Trajectory, dir: &Path) -> Result<(), WriteDatasetError> {
    truth
        .write_tum(dir.join("truth.tum"))
        .map_err(|e| WriteDatasetError::Truth(e.to_string()))
}

/// `carmen.clf`: the odometry poses as `ODOM` and the scans as `FLASER`/`ROBOTLASER1` (with the
/// latest odometry pose as laser and robot pose, the identity before the first), in stamp
/// order; `None` when the dataset has neither.
fn write_clf(data: &SimulatedDataset, dir: &Path) -> Result<Option<ManifestFile>, OutputError> {
    let wanted = |r: &&SimRecord| {
        matches!(
            r.payload,
            SimPayload::OdometryPose(_) | SimPayload::Laser(_)
        )
    };
    let recs: Vec<&SimRecord> = data.records.iter().filter(wanted).collect();
    if recs.is_empty() {
        return Ok(None);
    }
    let max_range = recs.iter().find_map(|r| match &r.payload {
        SimPayload::Laser(s) => Some(s.range_max),
        _ => None,
    });
    let mut channels: Vec<String> = Vec::new();
    for r in &recs {
        if !channels.contains(&r.channel) {
            channels.push(r.channel.clone());
        }
    }
    write_atomic(dir.join("carmen.clf"), |w| {
        writeln!(
            w,
            "# simulated by estimate-sensors; ODOM and laser messages in stamp order"
        )?;
        let mut odom = OdometryPose {
            pose: estimate_manifold::SE2::new(0.0, 0.0, 0.0),
            tv: None,
            rv: None,
        };
        for r in &recs {
            match &r.payload {
                SimPayload::OdometryPose(o) => {
                    odom = *o;
                    clf_odom(w, r.stamp, o)?;
                }
                SimPayload::Laser(s) => clf_laser(w, s, &odom)?,
                _ => {}
            }
        }
        Ok(())
    })?;
    Ok(Some(ManifestFile {
        path: "carmen.clf".into(),
        format: "carmen".into(),
        channels,
        content: match max_range {
            Some(m) => format!(
                "ODOM (odometry poses) and FLASER/ROBOTLASER1 (scans) lines (read_carmen with \
                 max_range = {m}: no return is written as {m})"
            ),
            None => "ODOM (odometry poses) lines (read_carmen)".into(),
        },
        records: recs.len(),
    }))
}
