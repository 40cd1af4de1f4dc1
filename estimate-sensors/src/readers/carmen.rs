//! CARMEN logs: the `.clf` message lines `ODOM`, `FLASER` and `ROBOTLASER1`, and the text
//! conversions `*.odom.txt` / `*.scans.txt` of the Freiburg intel/aces logs.
//!
//! Layouts (CARMEN 0.7 logger; `data/laser_2d/PROVENANCE.md`):
//! - `ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp`
//! - `FLASER n r_1..r_n x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname
//!   logger_timestamp` — no angles in the message: the beams span the 180° front field of view,
//!   first beam at −90° (right), counter-clockwise, step `π/(n − 1)` (the convention of the
//!   source repository's converter; 0.5° for 361 beams, π/179 for 180).
//! - `ROBOTLASER1 laser_type start_angle field_of_view angular_resolution maximum_range accuracy
//!   remission_mode n r_1..r_n m rem_1..rem_m laser_x laser_y laser_theta robot_x robot_y
//!   robot_theta laser_tv laser_rv forward_safety_dist side_safety_dist turn_axis
//!   ipc_timestamp ipc_hostname logger_timestamp`
//! - `*.odom.txt`: `ipc_timestamp x y theta tv rv`; `*.scans.txt`: `ipc_timestamp n r_1..r_n`.
//!
//! Stamps are the `ipc_timestamp` as logged (seconds; the log's epoch is the Unix epoch). Other
//! message types (PARAM, SYNC, RAWLASER*, ...) and `#` lines are ignored.

use std::f64::consts::PI;
use std::path::Path;

use estimate_manifold::SE2;

use super::odometry_pose::OdometryPose;
use super::{OnError, ReaderError, content_lines, parse_f64, parse_usize, read_text};
use crate::laser::LaserScan;

/// Options of the carmen readers.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CarmenOptions {
    /// What to do with a malformed line.
    pub on_error: OnError,
    /// `range_max` of FLASER / `.scans.txt` scans [m]; readings at or beyond it are "no return"
    /// (the Freiburg logs write 81.91/81.83 for no return). ROBOTLASER1 carries its own.
    pub max_range: f64,
    /// `range_min` of every scan [m].
    pub min_range: f64,
}

impl Default for CarmenOptions {
    fn default() -> Self {
        Self {
            on_error: OnError::Fail,
            max_range: 81.0,
            min_range: 0.0,
        }
    }
}

/// One record of a carmen log.
#[derive(Debug, Clone, PartialEq)]
pub enum CarmenRecord {
    /// An odometry pose.
    Odom {
        /// `ipc_timestamp` [s].
        stamp: f64,
        /// 1-based line.
        line: usize,
        /// The pose and velocities.
        odometry: OdometryPose,
    },
    /// A laser scan.
    Laser {
        /// 1-based line.
        line: usize,
        /// The scan (its `stamp` is the `ipc_timestamp`).
        scan: LaserScan,
        /// The laser's pose in the odometry frame, when the message has it.
        laser_pose: Option<SE2>,
        /// The robot's odometry pose at the scan, when the message has it.
        robot_pose: Option<SE2>,
    },
}

impl CarmenRecord {
    /// The record's stamp [s].
    pub fn stamp(&self) -> f64 {
        match self {
            CarmenRecord::Odom { stamp, .. } => *stamp,
            CarmenRecord::Laser { scan, .. } => scan.stamp,
        }
    }

    /// The record's 1-based line.
    pub fn line(&self) -> usize {
        match self {
            CarmenRecord::Odom { line, .. } | CarmenRecord::Laser { line, .. } => *line,
        }
    }
}

/// The records of a log and the lines skipped under `on_error = "skip"`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CarmenLog {
    /// The records in file order.
    pub records: Vec<CarmenRecord>,
    /// The malformed lines that were skipped.
    pub skipped: Vec<ReaderError>,
}

/// Which text layout a file has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    Clf,
    OdomTxt,
    ScansTxt,
}

struct Cursor<'a> {
    file: &'a Path,
    line: usize,
    tokens: Vec<&'a str>,
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn next(&mut self, field: &str) -> Result<&'a str, ReaderError> {
        let t = self.tokens.get(self.pos).copied().ok_or_else(|| {
            ReaderError::parse(self.file, self.line, field, "another field", "end of line")
        })?;
        self.pos += 1;
        Ok(t)
    }
    fn f64(&mut self, field: &str) -> Result<f64, ReaderError> {
        let t = self.next(field)?;
        parse_f64(self.file, self.line, field, t)
    }
    fn usize(&mut self, field: &str) -> Result<usize, ReaderError> {
        let t = self.next(field)?;
        parse_usize(self.file, self.line, field, t)
    }
    fn ranges(&mut self, n: usize, what: &str) -> Result<Vec<f64>, ReaderError> {
        (0..n)
            .map(|i| self.f64(&format!("{what}[{}]", i + 1)))
            .collect()
    }
    fn pose(&mut self, prefix: &str) -> Result<SE2, ReaderError> {
        let x = self.f64(&format!("{prefix}x"))?;
        let y = self.f64(&format!("{prefix}y"))?;
        let th = self.f64(&format!("{prefix}theta"))?;
        Ok(SE2::new(x, y, th))
    }
    fn end(&self, expected_after: &str) -> Result<(), ReaderError> {
        match self.tokens.get(self.pos) {
            None => Ok(()),
            Some(t) => Err(ReaderError::parse(
                self.file,
                self.line,
                format!("after {expected_after}"),
                "end of line",
                t,
            )),
        }
    }
}

fn flaser_scan(stamp: f64, ranges: Vec<f64>, o: &CarmenOptions) -> LaserScan {
    let n = ranges.len();
    LaserScan {
        stamp,
        angle_min: -PI / 2.0,
        angle_increment: if n > 1 { PI / (n - 1) as f64 } else { 0.0 },
        range_min: o.min_range,
        range_max: o.max_range,
        ranges,
    }
}

fn parse_line(
    c: &mut Cursor<'_>,
    layout: Layout,
    o: &CarmenOptions,
) -> Result<Option<CarmenRecord>, ReaderError> {
    let line = c.line;
    match layout {
        Layout::OdomTxt => {
            let stamp = c.f64("ipc_timestamp")?;
            let pose = c.pose("")?;
            let tv = c.f64("tv")?;
            let rv = c.f64("rv")?;
            c.end("rv")?;
            Ok(Some(CarmenRecord::Odom {
                stamp,
                line,
                odometry: OdometryPose {
                    pose,
                    tv: Some(tv),
                    rv: Some(rv),
                },
            }))
        }
        Layout::ScansTxt => {
            let stamp = c.f64("ipc_timestamp")?;
            let n = c.usize("num_readings")?;
            let ranges = c.ranges(n, "range")?;
            c.end(&format!("{n} ranges"))?;
            Ok(Some(CarmenRecord::Laser {
                line,
                scan: flaser_scan(stamp, ranges, o),
                laser_pose: None,
                robot_pose: None,
            }))
        }
        Layout::Clf => {
            let kind = c.next("message")?;
            match kind {
                "ODOM" => {
                    let pose = c.pose("")?;
                    let tv = c.f64("tv")?;
                    let rv = c.f64("rv")?;
                    let _accel = c.f64("accel")?;
                    let stamp = c.f64("ipc_timestamp")?;
                    c.next("ipc_hostname")?;
                    c.f64("logger_timestamp")?;
                    c.end("logger_timestamp")?;
                    Ok(Some(CarmenRecord::Odom {
                        stamp,
                        line,
                        odometry: OdometryPose {
                            pose,
                            tv: Some(tv),
                            rv: Some(rv),
                        },
                    }))
                }
                "FLASER" => {
                    let n = c.usize("num_readings")?;
                    let ranges = c.ranges(n, "range")?;
                    let laser_pose = c.pose("")?;
                    let robot_pose = c.pose("odom_")?;
                    let stamp = c.f64("ipc_timestamp")?;
                    c.next("ipc_hostname")?;
                    c.f64("logger_timestamp")?;
                    c.end("logger_timestamp")?;
                    Ok(Some(CarmenRecord::Laser {
                        line,
                        scan: flaser_scan(stamp, ranges, o),
                        laser_pose: Some(laser_pose),
                        robot_pose: Some(robot_pose),
                    }))
                }
                "ROBOTLASER1" => {
                    c.usize("laser_type")?;
                    let start_angle = c.f64("start_angle")?;
                    let _fov = c.f64("field_of_view")?;
                    let resolution = c.f64("angular_resolution")?;
                    let max_range = c.f64("maximum_range")?;
                    c.f64("accuracy")?;
                    c.usize("remission_mode")?;
                    let n = c.usize("num_readings")?;
                    let ranges = c.ranges(n, "range")?;
                    let m = c.usize("num_remissions")?;
                    c.ranges(m, "remission")?;
                    let laser_pose = c.pose("laser_pose_")?;
                    let robot_pose = c.pose("robot_pose_")?;
                    for f in [
                        "laser_tv",
                        "laser_rv",
                        "forward_safety_dist",
                        "side_safety_dist",
                        "turn_axis",
                    ] {
                        c.f64(f)?;
                    }
                    let stamp = c.f64("ipc_timestamp")?;
                    c.next("ipc_hostname")?;
                    c.f64("logger_timestamp")?;
                    c.end("logger_timestamp")?;
                    Ok(Some(CarmenRecord::Laser {
                        line,
                        scan: LaserScan {
                            stamp,
                            angle_min: start_angle,
                            angle_increment: resolution,
                            range_min: o.min_range,
                            range_max: max_range,
                            ranges,
                        },
                        laser_pose: Some(laser_pose),
                        robot_pose: Some(robot_pose),
                    }))
                }
                _ => Ok(None),
            }
        }
    }
}

fn parse(
    text: &str,
    file: &Path,
    layout: Layout,
    o: &CarmenOptions,
) -> Result<CarmenLog, ReaderError> {
    let mut log = CarmenLog::default();
    for (line, l) in content_lines(text) {
        let mut c = Cursor {
            file,
            line,
            tokens: l.split_whitespace().collect(),
            pos: 0,
        };
        match parse_line(&mut c, layout, o) {
            Ok(Some(r)) => log.records.push(r),
            Ok(None) => {}
            Err(e) => match o.on_error {
                OnError::Fail => return Err(e),
                OnError::Skip => log.skipped.push(e),
            },
        }
    }
    Ok(log)
}

/// Parse the text of a `.clf` carmen log (`ODOM`, `FLASER`, `ROBOTLASER1`); `file` names it in
/// errors.
pub fn parse_clf(
    text: &str,
    file: impl AsRef<Path>,
    o: &CarmenOptions,
) -> Result<CarmenLog, ReaderError> {
    parse(text, file.as_ref(), Layout::Clf, o)
}

/// Parse the text of an `*.odom.txt` file (`ipc_timestamp x y theta tv rv`).
pub fn parse_odom_txt(
    text: &str,
    file: impl AsRef<Path>,
    o: &CarmenOptions,
) -> Result<CarmenLog, ReaderError> {
    parse(text, file.as_ref(), Layout::OdomTxt, o)
}

/// Parse the text of a `*.scans.txt` file (`ipc_timestamp n r_1..r_n`).
pub fn parse_scans_txt(
    text: &str,
    file: impl AsRef<Path>,
    o: &CarmenOptions,
) -> Result<CarmenLog, ReaderError> {
    parse(text, file.as_ref(), Layout::ScansTxt, o)
}

/// Read a carmen file, choosing the layout by name: `*.odom.txt`, `*.scans.txt`, else `.clf`.
pub fn read_carmen(path: impl AsRef<Path>, o: &CarmenOptions) -> Result<CarmenLog, ReaderError> {
    let path = path.as_ref();
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let layout = if name.ends_with(".odom.txt") {
        Layout::OdomTxt
    } else if name.ends_with(".scans.txt") {
        Layout::ScansTxt
    } else {
        Layout::Clf
    };
    parse(&read_text(path)?, path, layout, o)
}
