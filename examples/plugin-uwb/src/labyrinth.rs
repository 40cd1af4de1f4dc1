//! The `uwb_labyrinth` source: the TU Chemnitz *Labyrinth* log (libRSF dataset format, see
//! `data/tuc_chemnitz/PROVENANCE.md` and the dataset's `readme.txt`), and its ground truth.
//!
//! One measurement per line, whitespace separated, first token the type, second the stamp (s):
//!
//! | type | fields after the stamp (1-based columns 3..) |
//! |---|---|
//! | `range2` | range (m), variance (m²), anchor x (m), anchor y (m), anchor id, SNR (always 0) |
//! | `odom2diff` | v_right (m/s), v_left (m/s), v_y (m/s), wheel base (m), var(v_r), var(v_l), var(v_y) |
//! | `point2` (GT file) | x (m), y (m), 4 covariance entries (zeros) |
//!
//! (The readme numbers the odometry variances 9-11; in the file they directly follow the wheel
//! base, so an `odom2diff` line has 9 fields.)
//!
//! `range2` becomes a [`UwbRange`] on the UWB channel. `odom2diff` gives wheel *speeds* (with
//! the wheel labels of [`WheelLabels`]: by default swapped against the readme) at a
//! stamp, while the framework's `diff_drive_odometry` sensor consumes a
//! [`WheelReading`]: the wheel *displacements since the previous reading*. The conversion is
//! `Δd = v̄ · (t_k − t_{k−1})` with `v̄` chosen by [`OdometryIntegration`] (default: the
//! trapezoid, the mean of the speeds at `t_{k−1}` and `t_k`). The first reading has no interval
//! and becomes `WheelReading { right: 0, left: 0 }` (the odometry sensor only anchors its chain
//! on it). The file lists every `range2` line before every `odom2diff` line; the source sorts
//! the measurements by stamp (stable), odometry first at equal stamps so that the odometry
//! sensor creates the state (with its prediction as initial guess) before the range factor on
//! it arrives.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use estimate::core::{
    BuildContext, ConfigError, Measurement, Origin, Source, SourceConfig, SourceError,
    submit_plugin, typetag,
};
use estimate::sensors::odometry::diff_drive::WheelReading;
use serde::{Deserialize, Serialize};

use crate::range::UwbRange;

/// How wheel speeds at the reading stamps become displacements over the interval between two
/// readings (`odometry_integration = "..."`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OdometryIntegration {
    /// `Δd = ½ (v_{k−1} + v_k) · Δt` (default).
    #[default]
    Trapezoid,
    /// `Δd = v_{k−1} · Δt`: the previous speed held over the interval.
    HoldPrevious,
    /// `Δd = v_k · Δt`: the speed at the end of the interval.
    HoldCurrent,
}

/// Which logged wheel speed is the right wheel (`wheel_labels = "..."`).
///
/// Checked against the ground truth: the log's turns come out counter-clockwise-positive in the
/// anchors' (ground-truth) frame only when its `v_right` column is taken as the *left* wheel, and
/// the dead-reckoned path then matches the ground truth best with a wheel separation of
/// 0.157 m = 2 × the logged 0.0785 m (which is therefore the wheel-to-centre distance): 0.06 m
/// ATE after SE(2) alignment, against 0.9 m with the labels as documented and 0.0785 m.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WheelLabels {
    /// Column 3 is the left wheel, column 4 the right one (default; see above).
    #[default]
    Swapped,
    /// Column 3 is the right wheel, as the readme says.
    AsDocumented,
}

/// Config of the `uwb_labyrinth` source.
///
/// ```toml
/// [source]
/// type = "uwb_labyrinth"
/// path = "../../data/tuc_chemnitz/Labyrinth_Indoor_UWB/Indoor_UWB_Input.txt"
/// uwb_channel = "uwb"             # default
/// odometry_channel = "wheels"     # default
/// odometry_integration = "trapezoid"   # or "hold_previous", "hold_current"
/// wheel_labels = "swapped"        # or "as_documented"; see WheelLabels
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabyrinthConfig {
    /// The `*_Input.txt` file (relative to the config file).
    pub path: PathBuf,
    /// Channel of the [`UwbRange`] payloads.
    #[serde(default = "default_uwb_channel")]
    pub uwb_channel: String,
    /// Channel of the [`WheelReading`] payloads.
    #[serde(default = "default_odometry_channel")]
    pub odometry_channel: String,
    /// Speed-to-displacement conversion.
    #[serde(default)]
    pub odometry_integration: OdometryIntegration,
    /// Which column is the right wheel.
    #[serde(default)]
    pub wheel_labels: WheelLabels,
}

fn default_uwb_channel() -> String {
    "uwb".into()
}

fn default_odometry_channel() -> String {
    "wheels".into()
}

impl LabyrinthConfig {
    /// A config for `path` with the default channels and integration.
    #[must_use]
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            uwb_channel: default_uwb_channel(),
            odometry_channel: default_odometry_channel(),
            odometry_integration: OdometryIntegration::default(),
            wheel_labels: WheelLabels::default(),
        }
    }
}

/// The parsed log: every measurement sorted by stamp (odometry first at equal stamps).
#[derive(Debug, Clone, Default)]
pub struct LabyrinthLog {
    /// The measurements.
    pub measurements: Vec<Measurement>,
}

impl LabyrinthLog {
    /// The number of measurements on `channel`.
    #[must_use]
    pub fn count(&self, channel: &str) -> usize {
        self.measurements
            .iter()
            .filter(|m| m.channel == channel)
            .count()
    }

    /// The first and last stamps on `channel`, if it has any measurement.
    #[must_use]
    pub fn stamp_range(&self, channel: &str) -> Option<(f64, f64)> {
        let mut it = self.measurements.iter().filter(|m| m.channel == channel);
        let first = it.next()?.stamp;
        let last = it.next_back().map_or(first, |m| m.stamp);
        Some((first, last))
    }
}

/// Reads and parses a Labyrinth input file (see [`parse_labyrinth`]).
///
/// # Errors
/// [`SourceError::Io`] if the file cannot be read, [`SourceError::Parse`] at `file:line` for a
/// malformed line.
pub fn read_labyrinth(path: &Path, config: &LabyrinthConfig) -> Result<LabyrinthLog, SourceError> {
    let text = std::fs::read_to_string(path).map_err(|source| SourceError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_labyrinth(&text, path, config)
}

/// A whitespace-separated line, its 1-based number and the file, for positioned errors.
struct Line<'a> {
    origin: Origin,
    tokens: Vec<&'a str>,
}

impl Line<'_> {
    fn error(&self, message: impl Into<String>) -> SourceError {
        SourceError::parse(self.origin.clone(), message)
    }

    fn expect_fields(&self, min: usize, layout: &str) -> Result<(), SourceError> {
        if self.tokens.len() < min {
            return Err(self.error(format!(
                "`{}` needs {min} fields ({layout}), found {}",
                self.tokens[0],
                self.tokens.len()
            )));
        }
        Ok(())
    }

    /// The finite number in 1-based column `col` (named `what` in messages).
    fn number(&self, col: usize, what: &str) -> Result<f64, SourceError> {
        let token = self.tokens.get(col - 1).copied().unwrap_or("");
        match token.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.error(format!(
                "column {col} ({what}): expected a finite number, found `{token}`"
            ))),
        }
    }
}

const RANGE_LAYOUT: &str = "range2 stamp range variance anchor_x anchor_y anchor_id [snr]";
const ODOM_LAYOUT: &str = "odom2diff stamp v_right v_left v_y wheel_base var_right var_left var_y";

/// Parses the text of a Labyrinth input file; `file` names it in the measurements' origins and
/// in errors. Blank lines and `#` comments are skipped.
///
/// # Errors
/// [`SourceError::Parse`] at `file:line`: an unknown type token, too few fields, a non-numeric
/// or non-finite field, a negative range or variance, a non-positive wheel base, or odometry
/// stamps that do not increase.
pub fn parse_labyrinth(
    text: &str,
    file: &Path,
    config: &LabyrinthConfig,
) -> Result<LabyrinthLog, SourceError> {
    // (stamp, odometry first, measurement)
    let mut out: Vec<(f64, u8, Measurement)> = Vec::new();
    let mut previous_odometry: Option<(f64, f64, f64)> = None;
    for (i, raw) in text.lines().enumerate() {
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let line = Line {
            origin: Origin::new(file, i + 1),
            tokens: trimmed.split_whitespace().collect(),
        };
        match line.tokens[0] {
            "range2" => {
                line.expect_fields(7, RANGE_LAYOUT)?;
                let stamp = line.number(2, "stamp")?;
                let range = line.number(3, "range")?;
                let variance = line.number(4, "range variance")?;
                let ax = line.number(5, "anchor x")?;
                let ay = line.number(6, "anchor y")?;
                if range < 0.0 {
                    return Err(line.error(format!(
                        "column 3 (range): expected a non-negative range, found {range}"
                    )));
                }
                if variance < 0.0 {
                    return Err(line.error(format!(
                        "column 4 (range variance): expected a non-negative variance, found {variance}"
                    )));
                }
                let payload = UwbRange {
                    anchor: line.tokens[6].to_owned(),
                    range,
                    variance: Some(variance),
                    anchor_position: Some([ax, ay, 0.0]),
                };
                out.push((
                    stamp,
                    1,
                    Measurement::new(stamp, &config.uwb_channel, line.origin.clone(), payload),
                ));
            }
            "odom2diff" => {
                line.expect_fields(9, ODOM_LAYOUT)?;
                let stamp = line.number(2, "stamp")?;
                let col3 = line.number(3, "v_right")?;
                let col4 = line.number(4, "v_left")?;
                let (v_right, v_left) = match config.wheel_labels {
                    WheelLabels::Swapped => (col4, col3),
                    WheelLabels::AsDocumented => (col3, col4),
                };
                line.number(5, "v_y")?;
                let wheel_base = line.number(6, "wheel_base")?;
                for (col, what) in [(7, "var_right"), (8, "var_left"), (9, "var_y")] {
                    line.number(col, what)?;
                }
                if wheel_base <= 0.0 {
                    return Err(line.error(format!(
                        "column 6 (wheel_base): expected a positive distance, found {wheel_base}"
                    )));
                }
                let reading = match previous_odometry {
                    None => WheelReading::new(0.0, 0.0),
                    Some((t0, r0, l0)) => {
                        let dt = stamp - t0;
                        if dt <= 0.0 {
                            return Err(line.error(format!(
                                "column 2 (stamp): odometry stamps must increase, found {stamp} after {t0}"
                            )));
                        }
                        let (vr, vl) = match config.odometry_integration {
                            OdometryIntegration::Trapezoid => {
                                (0.5 * (r0 + v_right), 0.5 * (l0 + v_left))
                            }
                            OdometryIntegration::HoldPrevious => (r0, l0),
                            OdometryIntegration::HoldCurrent => (v_right, v_left),
                        };
                        WheelReading::from_speeds(vr, vl, dt)
                    }
                };
                previous_odometry = Some((stamp, v_right, v_left));
                out.push((
                    stamp,
                    0,
                    Measurement::new(
                        stamp,
                        &config.odometry_channel,
                        line.origin.clone(),
                        reading,
                    ),
                ));
            }
            other => {
                return Err(line.error(format!(
                    "unknown measurement type `{other}`: expected `range2` or `odom2diff`"
                )));
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    Ok(LabyrinthLog {
        measurements: out.into_iter().map(|(_, _, m)| m).collect(),
    })
}

/// Parses a Labyrinth ground-truth file (`point2 t x y` + 4 zeros per line) into
/// `(stamp, x, y)` rows.
///
/// # Errors
/// [`SourceError::Parse`] at `file:line` for a malformed line.
pub fn parse_ground_truth(text: &str, file: &Path) -> Result<Vec<(f64, f64, f64)>, SourceError> {
    let mut rows = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let line = Line {
            origin: Origin::new(file, i + 1),
            tokens: trimmed.split_whitespace().collect(),
        };
        if line.tokens[0] != "point2" {
            return Err(line.error(format!(
                "unknown ground-truth type `{}`: expected `point2`",
                line.tokens[0]
            )));
        }
        line.expect_fields(4, "point2 stamp x y [covariance]")?;
        rows.push((
            line.number(2, "stamp")?,
            line.number(3, "x")?,
            line.number(4, "y")?,
        ));
    }
    Ok(rows)
}

/// The ground truth as a TUM trajectory (`t x y 0 0 0 0 1`: z = 0 and the identity orientation,
/// since the log has positions only; the ATE uses positions only). This is how
/// `Indoor_UWB_GT.tum` next to the log was made.
#[must_use]
pub fn ground_truth_to_tum(rows: &[(f64, f64, f64)]) -> String {
    let mut s = String::from("# timestamp x y z qx qy qz qw (from Indoor_UWB_GT.txt, point2)\n");
    for (t, x, y) in rows {
        s.push_str(&format!("{t} {x} {y} 0 0 0 0 1\n"));
    }
    s
}

/// The runtime source: reads the whole file on the first call.
struct LabyrinthSource {
    name: String,
    path: PathBuf,
    config: LabyrinthConfig,
    queue: Option<VecDeque<Measurement>>,
}

impl Source for LabyrinthSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        if self.queue.is_none() {
            match read_labyrinth(&self.path, &self.config) {
                Ok(log) => self.queue = Some(log.measurements.into()),
                Err(e) => {
                    self.queue = Some(VecDeque::new());
                    return Some(Err(e));
                }
            }
        }
        self.queue.as_mut()?.pop_front().map(Ok)
    }
}

#[typetag::serde(name = "uwb_labyrinth")]
impl SourceConfig for LabyrinthConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        let path = ctx.resolve(&self.path);
        if !path.is_file() {
            return Err(ctx.invalid(
                "path",
                format!("an existing file (`{}` not found)", path.display()),
            ));
        }
        if self.uwb_channel == self.odometry_channel {
            return Err(ctx.invalid(
                "odometry_channel",
                format!("a channel other than uwb_channel `{}`", self.uwb_channel),
            ));
        }
        Ok(Box::new(LabyrinthSource {
            name: path.display().to_string(),
            path,
            config: self.clone(),
            queue: None,
        }))
    }

    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    source,
    LabyrinthConfig,
    "TU Chemnitz Labyrinth log (libRSF format): range2 → UwbRange, odom2diff wheel speeds → WheelReading",
    example = LabyrinthConfig::new("data/tuc_chemnitz/Labyrinth_Indoor_UWB/Indoor_UWB_Input.txt")
);
