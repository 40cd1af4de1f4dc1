//! The readers as registered source plugins: `csv`, `nmea` and `carmen`.
//!
//! Each source checks at build time that its file exists, reads it on the first
//! `next_measurement`, and yields [`Measurement`]s with typed payloads in file order, each with
//! its file:line [`Origin`]. A malformed line is a [`SourceError::Parse`] at its file:line under
//! `on_error = "fail"` (default); under `"skip"` it is reported on stderr (once per line, at most
//! 20 lines plus a count) and the source goes on.
//!
//! Stamps are the file's own (CSV stamp column × `stamp_scale`, carmen `ipc_timestamp`), except
//! NMEA whose stamps are seconds since the log's epoch (its first timed sentence).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use estimate_core::{
    BuildContext, ConfigError, Measurement, Origin, Source, SourceConfig, SourceError,
    submit_plugin,
};
use serde::{Deserialize, Serialize};

use super::carmen::{CarmenOptions, CarmenRecord, read_carmen};
use super::csv::{CsvEnuColumns, CsvGnssColumns, CsvOptions, CsvPoseColumns, CsvTable};
use super::odometry_pose::OdometryPose;
use super::{OnError, ReaderError};
use crate::nmea::{NmeaAccuracy, NmeaOptions, read_nmea};

fn to_source_error(e: ReaderError) -> SourceError {
    match e {
        ReaderError::Io { file, message } => SourceError::Io {
            path: file,
            source: std::io::Error::other(message),
        },
        ReaderError::Parse {
            file,
            line,
            field,
            expected,
            found,
        } => SourceError::parse(
            Origin::new(file, line),
            format!("field `{field}`: expected {expected}, found `{found}`"),
        ),
    }
}

fn report_skipped(name: &str, skipped: &[ReaderError]) {
    for e in skipped.iter().take(20) {
        eprintln!("warning: source `{name}`: skipped {e}");
    }
    if skipped.len() > 20 {
        eprintln!(
            "warning: source `{name}`: ... {} more malformed lines skipped",
            skipped.len() - 20
        );
    }
}

fn existing(ctx: &BuildContext, path: &Path) -> Result<PathBuf, ConfigError> {
    let resolved = ctx.resolve(path);
    if resolved.is_file() {
        Ok(resolved)
    } else {
        Err(ctx.invalid(
            "path",
            format!("an existing file (`{}` not found)", resolved.display()),
        ))
    }
}

type Loader = Box<dyn FnOnce() -> Result<(Vec<Measurement>, Vec<ReaderError>), ReaderError> + Send>;

/// A source that reads its whole file on first use.
struct LoadedSource {
    name: String,
    loader: Option<Loader>,
    queue: VecDeque<Measurement>,
}

impl LoadedSource {
    fn new(path: &Path, loader: Loader) -> Self {
        Self {
            name: path.display().to_string(),
            loader: Some(loader),
            queue: VecDeque::new(),
        }
    }
}

impl Source for LoadedSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        if let Some(load) = self.loader.take() {
            match load() {
                Ok((items, skipped)) => {
                    report_skipped(&self.name, &skipped);
                    self.queue = items.into();
                }
                Err(e) => return Some(Err(to_source_error(e))),
            }
        }
        self.queue.pop_front().map(Ok)
    }
}

/// What the rows of a CSV source become (`payload = { kind = ..., columns... }`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CsvPayload {
    /// WGS-84 fixes → [`crate::gnss::GnssFix`].
    Gnss(CsvGnssColumns),
    /// Local positions → [`crate::gnss::PositionEnu`].
    Enu(CsvEnuColumns),
    /// Planar odometry poses → [`OdometryPose`].
    Pose(CsvPoseColumns),
    /// IMU samples → [`crate::imu::ImuSample`].
    Imu(crate::imu::CsvImuColumns),
    /// Headings → [`crate::heading::Heading`].
    Heading(crate::heading::CsvHeadingColumns),
    /// Ackermann speed and steering → [`crate::odometry::ackermann::AckermannReading`].
    Ackermann(crate::odometry::ackermann::CsvAckermannColumns),
}

/// Config of the `csv` source.
///
/// ```toml
/// [source]
/// type = "csv"
/// path = "gps_fix.csv"
/// channel = "gps"
/// payload = { kind = "gnss", stamp = "stamp_s", lat = "latitude_deg", lon = "longitude_deg",
///             alt = "altitude_m", var_east = "var_east_m2", var_north = "var_north_m2",
///             var_up = "var_up_m2" }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvSourceConfig {
    /// The file (relative to the config file).
    pub path: PathBuf,
    /// Channel of the measurements.
    pub channel: String,
    /// Column mapping and payload kind.
    pub payload: CsvPayload,
    /// Field delimiter (default `,`).
    #[serde(default = "default_delimiter")]
    pub delimiter: char,
    /// Comment character (lines starting with it are skipped), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment: Option<char>,
    /// Column names for a file without a header row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub header: Option<Vec<String>>,
    /// `"fail"` (default) or `"skip"`.
    #[serde(default)]
    pub on_error: OnError,
    /// Intervals `[t0, t1]` (stamps as in the file, after `stamp_scale`) whose rows go to
    /// `withheld_channel` instead of `channel`: artificial outages, so an evaluation can compare
    /// the estimate with measurements the estimator never saw.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub withhold: Vec<[f64; 2]>,
    /// Channel of the withheld rows (default: `channel` + `"_withheld"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub withheld_channel: Option<String>,
}

fn default_delimiter() -> char {
    ','
}

impl CsvSourceConfig {
    /// The reader options of this config.
    pub fn options(&self) -> CsvOptions {
        CsvOptions {
            delimiter: self.delimiter,
            comment: self.comment,
            on_error: self.on_error,
            header: self.header.clone(),
        }
    }
}

#[typetag::serde(name = "csv")]
impl SourceConfig for CsvSourceConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        let path = existing(ctx, &self.path)?;
        if let Some(w) = self
            .withhold
            .iter()
            .find(|w| !(w[0].is_finite() && w[1].is_finite() && w[0] <= w[1]))
        {
            return Err(ctx.invalid(
                "withhold",
                format!("intervals [t0, t1] of finite stamps with t0 <= t1, got {w:?}"),
            ));
        }
        let (options, payload, channel, p) = (
            self.options(),
            self.payload.clone(),
            self.channel.clone(),
            path.clone(),
        );
        let withhold = self.withhold.clone();
        let withheld_channel = self
            .withheld_channel
            .clone()
            .unwrap_or_else(|| format!("{}_withheld", self.channel));
        let loader: Loader = Box::new(move || {
            let mut table = CsvTable::read(&p, &options)?;
            // Each row at its stamp, on the withheld channel inside a `withhold` interval.
            let at = |stamp: f64| {
                if withhold.iter().any(|w| w[0] <= stamp && stamp <= w[1]) {
                    &withheld_channel
                } else {
                    &channel
                }
            };
            macro_rules! rows {
                ($columns:expr) => {
                    $columns
                        .read(&mut table)?
                        .into_iter()
                        .map(|s| {
                            let origin = Origin::new(p.clone(), s.line);
                            Measurement::new(s.stamp, at(s.stamp).clone(), origin, s.value)
                        })
                        .collect()
                };
            }
            let items: Vec<Measurement> = match &payload {
                CsvPayload::Gnss(c) => rows!(c),
                CsvPayload::Enu(c) => rows!(c),
                CsvPayload::Pose(c) => rows!(c),
                CsvPayload::Imu(c) => rows!(c),
                CsvPayload::Heading(c) => rows!(c),
                CsvPayload::Ackermann(c) => rows!(c),
            };
            Ok((items, table.skipped))
        });
        Ok(Box::new(LoadedSource::new(&path, loader)))
    }

    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    source,
    CsvSourceConfig,
    "CSV with a header; columns mapped to GNSS fixes, ENU positions, odometry poses, IMU samples or headings",
    example = CsvSourceConfig {
        path: "gps_fix.csv".into(),
        channel: "gps".into(),
        payload: CsvPayload::Gnss(CsvGnssColumns::robot_localization()),
        delimiter: ',',
        comment: None,
        header: None,
        on_error: OnError::Fail,
        withhold: Vec::new(),
        withheld_channel: None,
    }
);

fn default_gnss_channel() -> String {
    "gnss".into()
}

fn default_true() -> bool {
    true
}

/// Config of the `nmea` source (GGA/RMC → [`crate::gnss::GnssFix`], with the covariance of
/// GST or HDOP × UERE, see [`crate::nmea::accuracy`]).
///
/// ```toml
/// [source]
/// type = "nmea"
/// path = "receiver.nmea"
/// channel = "gnss"
/// on_error = "skip"        # or "fail" (default)
/// accuracy = { uere = { autonomous = 5.0, rtk_fixed = 0.02 }, vertical_ratio = 1.5 }  # optional
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NmeaSourceConfig {
    /// The log file.
    pub path: PathBuf,
    /// Channel of the fixes.
    #[serde(default = "default_gnss_channel")]
    pub channel: String,
    /// `"fail"` (default) or `"skip"`.
    #[serde(default)]
    pub on_error: OnError,
    /// Whether sentences without a checksum are errors (default true).
    #[serde(default = "default_true")]
    pub require_checksum: bool,
    /// Fix covariances from GST or HDOP × UERE ([`NmeaAccuracy`]; default on).
    #[serde(default)]
    pub accuracy: NmeaAccuracy,
}

#[typetag::serde(name = "nmea")]
impl SourceConfig for NmeaSourceConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        let path = existing(ctx, &self.path)?;
        if let Some(field) = self.accuracy.invalid_field() {
            return Err(ctx.invalid(&format!("accuracy.{field}"), "a finite positive number"));
        }
        let options = NmeaOptions {
            on_error: self.on_error,
            require_checksum: self.require_checksum,
            accuracy: self.accuracy,
        };
        let (channel, p) = (self.channel.clone(), path.clone());
        let loader: Loader = Box::new(move || {
            let log = read_nmea(&p, &options)?;
            let items = log
                .fixes
                .into_iter()
                .map(|f| {
                    Measurement::new(
                        f.stamp,
                        channel.clone(),
                        Origin::new(p.clone(), f.line),
                        f.fix,
                    )
                })
                .collect();
            Ok((items, log.skipped))
        });
        Ok(Box::new(LoadedSource::new(&path, loader)))
    }

    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    source,
    NmeaSourceConfig,
    "NMEA 0183 GGA/RMC log (checksums verified) as WGS-84 GNSS fixes",
    example = NmeaSourceConfig {
        path: "receiver.nmea".into(),
        channel: "gnss".into(),
        on_error: OnError::Fail,
        require_checksum: true,
        accuracy: NmeaAccuracy::default(),
    }
);

fn default_odom_channel() -> String {
    "odom".into()
}

fn default_laser_channel() -> String {
    "laser".into()
}

/// Config of the `carmen` source: `.clf` logs (ODOM, FLASER, ROBOTLASER1) and the
/// `*.odom.txt` / `*.scans.txt` conversions → [`OdometryPose`] and [`crate::laser::LaserScan`].
///
/// ```toml
/// [source]
/// type = "carmen"
/// path = "mit-csail.clf"
/// laser_odometry = true    # also emit the odometry pose stored in each laser message
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarmenSourceConfig {
    /// The log file.
    pub path: PathBuf,
    /// Channel of the odometry poses.
    #[serde(default = "default_odom_channel")]
    pub odom_channel: String,
    /// Channel of the scans.
    #[serde(default = "default_laser_channel")]
    pub laser_channel: String,
    /// Also emit the robot's odometry pose carried by each FLASER/ROBOTLASER1 message (for logs
    /// without ODOM lines, e.g. mit-csail).
    #[serde(default)]
    pub laser_odometry: bool,
    /// `"fail"` (default) or `"skip"`.
    #[serde(default)]
    pub on_error: OnError,
    /// `range_max` of FLASER / `.scans.txt` scans [m] (default 81: the Freiburg logs write
    /// 81.91/81.83 for no return).
    #[serde(default = "default_max_range")]
    pub max_range: f64,
    /// `range_min` of every scan [m] (default 0).
    #[serde(default)]
    pub min_range: f64,
}

fn default_max_range() -> f64 {
    CarmenOptions::default().max_range
}

impl CarmenSourceConfig {
    /// The reader options of this config.
    pub fn options(&self) -> CarmenOptions {
        CarmenOptions {
            on_error: self.on_error,
            max_range: self.max_range,
            min_range: self.min_range,
        }
    }
}

#[typetag::serde(name = "carmen")]
impl SourceConfig for CarmenSourceConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        let path = existing(ctx, &self.path)?;
        if !(self.max_range > self.min_range && self.min_range >= 0.0) {
            return Err(ctx.invalid("max_range", "max_range > min_range >= 0"));
        }
        let cfg = self.clone();
        let p = path.clone();
        let loader: Loader = Box::new(move || {
            let log = read_carmen(&p, &cfg.options())?;
            let mut items = Vec::with_capacity(log.records.len());
            for r in log.records {
                let origin = Origin::new(p.clone(), r.line());
                match r {
                    CarmenRecord::Odom {
                        stamp, odometry, ..
                    } => {
                        items.push(Measurement::new(
                            stamp,
                            cfg.odom_channel.clone(),
                            origin,
                            odometry,
                        ));
                    }
                    CarmenRecord::Laser {
                        scan, robot_pose, ..
                    } => {
                        let stamp = scan.stamp;
                        if let (true, Some(pose)) = (cfg.laser_odometry, robot_pose) {
                            let odo = OdometryPose {
                                pose,
                                tv: None,
                                rv: None,
                            };
                            items.push(Measurement::new(
                                stamp,
                                cfg.odom_channel.clone(),
                                origin.clone(),
                                odo,
                            ));
                        }
                        items.push(Measurement::new(
                            stamp,
                            cfg.laser_channel.clone(),
                            origin,
                            scan,
                        ));
                    }
                }
            }
            Ok((items, log.skipped))
        });
        Ok(Box::new(LoadedSource::new(&path, loader)))
    }

    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    source,
    CarmenSourceConfig,
    "CARMEN log (ODOM, FLASER, ROBOTLASER1; intel/aces .odom.txt/.scans.txt) as odometry poses and laser scans",
    example = CarmenSourceConfig {
        path: "mit-csail.clf".into(),
        odom_channel: "odom".into(),
        laser_channel: "laser".into(),
        laser_odometry: true,
        on_error: OnError::Fail,
        max_range: 81.0,
        min_range: 0.0,
    }
);
