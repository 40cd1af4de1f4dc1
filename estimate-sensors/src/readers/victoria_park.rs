//! The Victoria Park (ACFR, Guivant & Nebot 2001) log as one source plugin, `victoria_park`:
//! the dead-reckoning file `aa3_dr.csv` (`time_ms,speed_mps,steering_rad`, 40 Hz) and the GPS file
//! `aa3_gpsx.csv` (`timeGps_ms,Lo_m,La_m`, 5 Hz nominal, local east/north metres) merged into one
//! time-ordered stream of [`AckermannReading`]s (channel `odometry`) and [`PositionEnu`] fixes
//! (channel `gps`).
//!
//! ```toml
//! [source]
//! type = "victoria_park"
//! dr = "aa3_mat_as_csv/aa3_dr.csv"
//! gps = "aa3_mat_as_csv/aa3_gpsx.csv"
//! # optional, with their defaults:
//! odometry_channel = "odometry"
//! gps_channel = "gps"
//! wheelbase = 2.83                 # L [m]
//! encoder_offset = 0.76            # H [m]: rear-left encoder wheel to the rear-axle centre
//! steering_calibration = [1.0, 0.0] # α = scale·steering_rad + offset; ACFR ASCII: [1.05919, 0.00261]
//! gps_origin = "first_fix"         # or "file": keep the file's local coordinates
//! # until = 120.0                  # stop after this stamp [s]
//! # withhold = [[300.0, 330.0]]    # fixes in these intervals go to `withheld_channel` instead
//! withheld_channel = "gps_withheld"
//! ```
//!
//! # Time
//! Both files stamp in integer **milliseconds** of one clock with an arbitrary origin (info.txt:
//! "time: in millisecs"). Stamps here are seconds since the log's start, the earliest stamp of
//! either file (the first GPS fix, 20 967 ms) — the time base of the ACFR ASCII release
//! (`t = (t_ms − 20 967)/1000`), so stamps agree with `DRS.txt`/`GPS.txt`.
//!
//! # Odometry: the ACFR vehicle model
//! The speed encoder is on the **rear-left wheel**, `H = 0.76 m` left of the rear-axle centre;
//! `L = 2.83 m` is the wheelbase (info.txt "CAR parameters"; Guivant & Nebot 2001, and the ACFR
//! dataset documentation). With the bicycle yaw rate `ω = v_c tan α / L` the point `(0, H)` moves
//! at `v_e = v_c − ω H`, hence the rear-axle-centre speed of the standard model
//! `v_c = v_e / (1 − tan(α) · H / L)` (positive `α` turns left, the inner left wheel is slower).
//! The readings carry `v_c`, so the `ackermann_odometry` sensor (bicycle model about the
//! rear-axle centre) needs no Victoria-Park-specific option. The laser sits `a = 0.95 m` ahead
//! of the front axle and `b = 0.5 m` left; the GPS antenna position is not documented.
//!
//! The steering of `aa3_dr.mat` is the original calibration; the ACFR ASCII release (`DRS.txt`)
//! re-calibrated it as `1.05919·α + 0.00261` (PROVENANCE.md, fit residual 3e-5 rad), which
//! `steering_calibration` applies (before the speed conversion).
//!
//! Each reading is the motion *since the previous reading* (what `ackermann_odometry` expects):
//! the speed and steering of the newest DR sample at or before the start of the interval, held
//! over it (zero-order hold). The first DR sample only anchors the chain (`dt = 0`). To give every
//! GPS fix a state of its own on the odometry chain, an extra reading is emitted at each fix's
//! stamp that falls between two DR samples (the same held input, split at the fix: an exact
//! split of the zero-order hold), always *before* the fix at equal stamps. Fixes before the first
//! DR sample (the log's first fix) or after the last have no odometry state and are dropped;
//! `gps_origin` still counts them.
//!
//! # GPS
//! `Lo_m`/`La_m` are already local metric east/north. With `gps_origin = "first_fix"` (default)
//! the first fix of the file is subtracted, as in the ACFR ASCII release, so the vehicle starts
//! near the origin where the odometry chain starts. The fixes carry no covariance (the `gnss`
//! sensor's sigmas apply). The log has outages (up to 58 s) and jumps (info.txt: "the gps unit
//! was failing, it is possible to see jumps and regions without gps data"); gate them in the
//! `gnss` sensor.
//!
//! # Withholding fixes
//! `withhold = [[t0, t1], ...]` moves the fixes with `t0 ≤ t ≤ t1` to `withheld_channel` (no
//! sensor should listen there): artificial outages whose fixes are still in the stream (and have
//! odometry states at their stamps), so an evaluation can compare the estimate with them.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use estimate_core::{
    BuildContext, ConfigError, Measurement, Origin, Source, SourceConfig, SourceError,
    submit_plugin,
};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::csv::Stamped;
use super::{OnError, ReaderError, content_lines, parse_f64, read_text};
use crate::gnss::PositionEnu;
use crate::odometry::ackermann::AckermannReading;

/// One row of `aa3_dr.csv`: the raw (rear-left wheel) speed and steering at a stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrSample {
    /// The file's stamp [ms].
    pub time_ms: i64,
    /// Speed of the rear-left wheel `v_e` [m/s].
    pub speed: f64,
    /// Steering angle `α` [rad], positive left.
    pub steering: f64,
}

/// One row of `aa3_gpsx.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsSample {
    /// The file's stamp [ms].
    pub time_ms: i64,
    /// Local east (`Lo_m`) and north (`La_m`) [m].
    pub en: Vector2<f64>,
}

/// The ACFR ute's geometry needed by the speed conversion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleGeometry {
    /// Wheelbase `L` [m] (2.83).
    pub wheelbase: f64,
    /// Lateral offset `H` of the encoder wheel (rear-left) from the rear-axle centre [m] (0.76).
    pub encoder_offset: f64,
}

impl Default for VehicleGeometry {
    fn default() -> Self {
        Self {
            wheelbase: 2.83,
            encoder_offset: 0.76,
        }
    }
}

impl VehicleGeometry {
    /// The rear-axle-centre speed `v_c = v_e / (1 − tan(α) · H / L)` for the encoder speed
    /// `v_e` at steering `α`; `None` when the denominator is below 0.05 (steering far outside
    /// the vehicle's range, |α| > 74° with the ute's geometry).
    pub fn centre_speed(&self, encoder_speed: f64, steering: f64) -> Option<f64> {
        let den = 1.0 - steering.tan() * self.encoder_offset / self.wheelbase;
        (den >= 0.05 && steering.abs() < std::f64::consts::FRAC_PI_2).then(|| encoder_speed / den)
    }
}

fn parse_ms(file: &Path, line: usize, field: &str, token: &str) -> Result<i64, ReaderError> {
    token
        .trim()
        .parse::<i64>()
        .map_err(|_| ReaderError::parse(file, line, field, "an integer time in ms", token))
}

fn rows<T>(
    text: &str,
    file: &Path,
    on_error: OnError,
    names: [&str; 3],
    build: impl Fn(i64, f64, f64) -> T,
    time: impl Fn(&T) -> i64,
) -> Result<(Vec<Stamped<T>>, Vec<ReaderError>), ReaderError> {
    let mut out: Vec<Stamped<T>> = Vec::new();
    let mut skipped = Vec::new();
    for (line, l) in content_lines(text) {
        let parsed = (|| {
            let f: Vec<&str> = l.split(',').collect();
            if f.len() != 3 {
                return Err(ReaderError::parse(
                    file,
                    line,
                    "row",
                    format!("3 comma-separated fields ({})", names.join(",")),
                    format!("{} fields: {l}", f.len()),
                ));
            }
            let t = parse_ms(file, line, names[0], f[0])?;
            let a = parse_f64(file, line, names[1], f[1])?;
            let b = parse_f64(file, line, names[2], f[2])?;
            if let Some(prev) = out.last() {
                if t <= time(&prev.value) {
                    return Err(ReaderError::parse(
                        file,
                        line,
                        names[0],
                        format!("a time after the previous row's {} ms", time(&prev.value)),
                        f[0],
                    ));
                }
            }
            Ok(Stamped {
                stamp: t as f64 * 1e-3,
                line,
                value: build(t, a, b),
            })
        })();
        match parsed {
            Ok(v) => out.push(v),
            Err(e) if on_error == OnError::Skip => skipped.push(e),
            Err(e) => return Err(e),
        }
    }
    Ok((out, skipped))
}

/// Parse `aa3_dr.csv` text (`time_ms,speed_mps,steering_rad`, `#` header). `stamp` of each row is
/// the file's clock in seconds (`time_ms / 1000`). Times must increase strictly.
pub fn parse_victoria_dr(
    text: &str,
    file: impl AsRef<Path>,
    on_error: OnError,
) -> Result<(Vec<Stamped<DrSample>>, Vec<ReaderError>), ReaderError> {
    rows(
        text,
        file.as_ref(),
        on_error,
        ["time_ms", "speed_mps", "steering_rad"],
        |time_ms, speed, steering| DrSample {
            time_ms,
            speed,
            steering,
        },
        |s| s.time_ms,
    )
}

/// Parse `aa3_gpsx.csv` text (`timeGps_ms,Lo_m,La_m`, `#` header) keeping the integer ms clock
/// (see also [`super::gps_files::parse_victoria_aa3_gps`], which gives [`PositionEnu`]s). Times
/// must increase strictly.
pub fn parse_victoria_gps_ms(
    text: &str,
    file: impl AsRef<Path>,
    on_error: OnError,
) -> Result<(Vec<Stamped<GpsSample>>, Vec<ReaderError>), ReaderError> {
    rows(
        text,
        file.as_ref(),
        on_error,
        ["timeGps_ms", "Lo_m", "La_m"],
        |time_ms, e, n| GpsSample {
            time_ms,
            en: Vector2::new(e, n),
        },
        |s| s.time_ms,
    )
}

/// Where the GPS coordinates are counted from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GpsOrigin {
    /// Subtract the file's first fix (the ACFR ASCII convention).
    #[default]
    FirstFix,
    /// Keep the file's local coordinates.
    File,
}

/// How the two files become one stream (everything of [`VictoriaParkConfig`] but the paths).
#[derive(Debug, Clone, PartialEq)]
pub struct VictoriaParkOptions {
    /// Channel of the [`AckermannReading`]s.
    pub odometry_channel: String,
    /// Channel of the used fixes.
    pub gps_channel: String,
    /// Channel of the withheld fixes.
    pub withheld_channel: String,
    /// The speed conversion's geometry.
    pub geometry: VehicleGeometry,
    /// Steering calibration `α = scale · α_file + offset` (identity by default).
    pub steering_calibration: [f64; 2],
    /// Origin of the GPS coordinates.
    pub gps_origin: GpsOrigin,
    /// Last stamp emitted [s since the log's start], if limited.
    pub until: Option<f64>,
    /// Intervals `[t0, t1]` [s] whose fixes go to the withheld channel.
    pub withhold: Vec<[f64; 2]>,
}

impl Default for VictoriaParkOptions {
    fn default() -> Self {
        Self {
            odometry_channel: default_odometry_channel(),
            gps_channel: default_gps_channel(),
            withheld_channel: default_withheld_channel(),
            geometry: VehicleGeometry::default(),
            steering_calibration: [1.0, 0.0],
            gps_origin: GpsOrigin::default(),
            until: None,
            withhold: Vec::new(),
        }
    }
}

impl VictoriaParkOptions {
    /// Whether a fix at `t` [s] is withheld.
    pub fn is_withheld(&self, t: f64) -> bool {
        self.withhold.iter().any(|w| w[0] <= t && t <= w[1])
    }
}

/// The parsed log: DR samples and GPS fixes with their file lines.
#[derive(Debug, Clone, PartialEq)]
pub struct VictoriaParkLog {
    /// The DR file.
    pub dr_file: PathBuf,
    /// The GPS file.
    pub gps_file: PathBuf,
    /// `aa3_dr.csv` rows.
    pub dr: Vec<Stamped<DrSample>>,
    /// `aa3_gpsx.csv` rows.
    pub gps: Vec<Stamped<GpsSample>>,
}

impl VictoriaParkLog {
    /// Reads both files; the skipped lines (under `skip`) are returned alongside.
    ///
    /// # Errors
    /// [`ReaderError`] naming the file and line.
    pub fn read(
        dr: impl AsRef<Path>,
        gps: impl AsRef<Path>,
        on_error: OnError,
    ) -> Result<(Self, Vec<ReaderError>), ReaderError> {
        let (dr, gps) = (dr.as_ref(), gps.as_ref());
        let (dr_rows, mut skipped) = parse_victoria_dr(&read_text(dr)?, dr, on_error)?;
        let (gps_rows, s2) = parse_victoria_gps_ms(&read_text(gps)?, gps, on_error)?;
        skipped.extend(s2);
        Ok((
            Self {
                dr_file: dr.to_path_buf(),
                gps_file: gps.to_path_buf(),
                dr: dr_rows,
                gps: gps_rows,
            },
            skipped,
        ))
    }

    /// The log's epoch [ms]: the earliest stamp of either file.
    pub fn epoch_ms(&self) -> i64 {
        let d = self.dr.first().map(|s| s.value.time_ms);
        let g = self.gps.first().map(|s| s.value.time_ms);
        match (d, g) {
            (Some(d), Some(g)) => d.min(g),
            (Some(t), None) | (None, Some(t)) => t,
            (None, None) => 0,
        }
    }

    /// The merged, time-ordered measurements (see the module documentation).
    ///
    /// # Errors
    /// [`ReaderError::Parse`] at the DR line whose steering makes the speed conversion singular.
    pub fn measurements(&self, o: &VictoriaParkOptions) -> Result<Vec<Measurement>, ReaderError> {
        let epoch = self.epoch_ms();
        let secs = |ms: i64| (ms - epoch) as f64 * 1e-3;
        let origin = match (o.gps_origin, self.gps.first()) {
            (GpsOrigin::FirstFix, Some(f)) => f.value.en,
            _ => Vector2::zeros(),
        };
        let until = o.until.unwrap_or(f64::INFINITY);
        let mut out = Vec::with_capacity(self.dr.len() + 2 * self.gps.len());
        let Some(first) = self.dr.first() else {
            return Ok(out);
        };
        let dr_origin = |line| Origin::new(self.dr_file.clone(), line);
        // The held input: (v_c, α, line) of the newest DR sample at or before the last event.
        let [scale, offset] = o.steering_calibration;
        let convert = |s: &Stamped<DrSample>| {
            let steering = scale * s.value.steering + offset;
            o.geometry
                .centre_speed(s.value.speed, steering)
                .map(|v| (v, steering, s.line))
                .ok_or_else(|| {
                    ReaderError::parse(
                        &self.dr_file,
                        s.line,
                        "steering_rad",
                        format!(
                            "a steering angle with 1 − tan(α)·H/L ≥ 0.05 (H = {}, L = {})",
                            o.geometry.encoder_offset, o.geometry.wheelbase
                        ),
                        steering.to_string(),
                    )
                })
        };
        let mut held = convert(first)?;
        let mut last_ms = first.value.time_ms;
        if secs(last_ms) > until {
            return Ok(out);
        }
        out.push(Measurement::new(
            secs(last_ms),
            o.odometry_channel.clone(),
            dr_origin(first.line),
            AckermannReading {
                speed: held.0,
                steering: held.1,
                dt: 0.0,
            },
        ));
        let mut gps = self
            .gps
            .iter()
            .skip_while(|g| g.value.time_ms < first.value.time_ms)
            .peekable();
        let mut odometry_at = |ms: i64, held: (f64, f64, usize), out: &mut Vec<Measurement>| {
            if ms > last_ms {
                out.push(Measurement::new(
                    secs(ms),
                    o.odometry_channel.clone(),
                    dr_origin(held.2),
                    AckermannReading {
                        speed: held.0,
                        steering: held.1,
                        dt: (ms - last_ms) as f64 * 1e-3,
                    },
                ));
                last_ms = ms;
            }
        };
        for s in self.dr.iter().skip(1) {
            // Fixes up to (and at) this DR sample, each with an odometry state of its own.
            while let Some(g) = gps.next_if(|g| g.value.time_ms <= s.value.time_ms) {
                let t = secs(g.value.time_ms);
                if t > until {
                    return Ok(out);
                }
                odometry_at(g.value.time_ms, held, &mut out);
                let channel = if o.is_withheld(t) {
                    &o.withheld_channel
                } else {
                    &o.gps_channel
                };
                let en = g.value.en - origin;
                out.push(Measurement::new(
                    t,
                    channel.clone(),
                    Origin::new(self.gps_file.clone(), g.line),
                    PositionEnu {
                        enu: Vector3::new(en.x, en.y, 0.0),
                        covariance: None,
                    },
                ));
            }
            if secs(s.value.time_ms) > until {
                return Ok(out);
            }
            odometry_at(s.value.time_ms, held, &mut out);
            held = convert(s)?;
        }
        Ok(out)
    }
}

fn default_odometry_channel() -> String {
    "odometry".into()
}

fn default_gps_channel() -> String {
    "gps".into()
}

fn default_withheld_channel() -> String {
    "gps_withheld".into()
}

fn default_calibration() -> [f64; 2] {
    [1.0, 0.0]
}

fn default_wheelbase() -> f64 {
    VehicleGeometry::default().wheelbase
}

fn default_encoder_offset() -> f64 {
    VehicleGeometry::default().encoder_offset
}

/// Config of the `victoria_park` source (see the [module documentation](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VictoriaParkConfig {
    /// `aa3_dr.csv` (relative to the config file).
    pub dr: PathBuf,
    /// `aa3_gpsx.csv` (relative to the config file).
    pub gps: PathBuf,
    /// Channel of the [`AckermannReading`]s (default `odometry`).
    #[serde(default = "default_odometry_channel")]
    pub odometry_channel: String,
    /// Channel of the GPS fixes (default `gps`).
    #[serde(default = "default_gps_channel")]
    pub gps_channel: String,
    /// Wheelbase `L` [m] (default 2.83).
    #[serde(default = "default_wheelbase")]
    pub wheelbase: f64,
    /// Lateral offset `H` of the rear-left encoder wheel [m] (default 0.76).
    #[serde(default = "default_encoder_offset")]
    pub encoder_offset: f64,
    /// Steering calibration `[scale, offset]`: `α = scale · steering_rad + offset` (default
    /// `[1, 0]`; the ACFR ASCII release's re-calibration is `[1.05919, 0.00261]`).
    #[serde(default = "default_calibration")]
    pub steering_calibration: [f64; 2],
    /// `"first_fix"` (default) or `"file"`.
    #[serde(default)]
    pub gps_origin: GpsOrigin,
    /// Stop after this stamp [s since the log's start].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until: Option<f64>,
    /// Intervals `[t0, t1]` [s] whose fixes go to `withheld_channel` (artificial outages).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub withhold: Vec<[f64; 2]>,
    /// Channel of the withheld fixes (default `gps_withheld`).
    #[serde(default = "default_withheld_channel")]
    pub withheld_channel: String,
    /// `"fail"` (default) or `"skip"`.
    #[serde(default)]
    pub on_error: OnError,
}

impl VictoriaParkConfig {
    /// The stream options of this config.
    pub fn options(&self) -> VictoriaParkOptions {
        VictoriaParkOptions {
            odometry_channel: self.odometry_channel.clone(),
            gps_channel: self.gps_channel.clone(),
            withheld_channel: self.withheld_channel.clone(),
            geometry: VehicleGeometry {
                wheelbase: self.wheelbase,
                encoder_offset: self.encoder_offset,
            },
            steering_calibration: self.steering_calibration,
            gps_origin: self.gps_origin,
            until: self.until,
            withhold: self.withhold.clone(),
        }
    }

    fn check(&self, ctx: &BuildContext) -> Result<(), ConfigError> {
        if !(self.wheelbase.is_finite() && self.wheelbase > 0.0) {
            return Err(ctx.invalid("wheelbase", "a finite positive length [m]"));
        }
        if !(self.encoder_offset.is_finite() && self.encoder_offset >= 0.0) {
            return Err(ctx.invalid("encoder_offset", "a finite non-negative length [m]"));
        }
        if self.steering_calibration.iter().any(|v| !v.is_finite()) {
            return Err(ctx.invalid(
                "steering_calibration",
                "[scale, offset], two finite numbers",
            ));
        }
        if self.until.is_some_and(|u| !u.is_finite()) {
            return Err(ctx.invalid("until", "a finite stamp [s]"));
        }
        if let Some(i) = self
            .withhold
            .iter()
            .position(|w| !(w[0].is_finite() && w[1].is_finite() && w[0] <= w[1]))
        {
            return Err(ctx.invalid(
                &format!("withhold[{i}]"),
                "an interval [t0, t1] of finite stamps with t0 <= t1",
            ));
        }
        let channels = [
            &self.odometry_channel,
            &self.gps_channel,
            &self.withheld_channel,
        ];
        if channels[0] == channels[1] || channels[0] == channels[2] || channels[1] == channels[2] {
            return Err(ctx.invalid(
                "withheld_channel",
                "three distinct channels (odometry_channel, gps_channel, withheld_channel)",
            ));
        }
        Ok(())
    }
}

fn existing(ctx: &BuildContext, field: &str, path: &Path) -> Result<PathBuf, ConfigError> {
    let resolved = ctx.resolve(path);
    if resolved.is_file() {
        Ok(resolved)
    } else {
        Err(ctx.invalid(
            field,
            format!("an existing file (`{}` not found)", resolved.display()),
        ))
    }
}

/// The runtime source: reads both files on the first call.
struct VictoriaParkSource {
    name: String,
    pending: Option<(PathBuf, PathBuf, OnError, VictoriaParkOptions)>,
    queue: VecDeque<Measurement>,
}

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

impl Source for VictoriaParkSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn next_measurement(&mut self) -> Option<Result<Measurement, SourceError>> {
        if let Some((dr, gps, on_error, options)) = self.pending.take() {
            let loaded = VictoriaParkLog::read(&dr, &gps, on_error).and_then(|(log, skipped)| {
                for e in skipped.iter().take(20) {
                    eprintln!("warning: source `{}`: skipped {e}", self.name);
                }
                log.measurements(&options)
            });
            match loaded {
                Ok(items) => self.queue = items.into(),
                Err(e) => return Some(Err(to_source_error(e))),
            }
        }
        self.queue.pop_front().map(Ok)
    }
}

#[typetag::serde(name = "victoria_park")]
impl SourceConfig for VictoriaParkConfig {
    fn build(&self, ctx: &BuildContext) -> Result<Box<dyn Source>, ConfigError> {
        self.check(ctx)?;
        let dr = existing(ctx, "dr", &self.dr)?;
        let gps = existing(ctx, "gps", &self.gps)?;
        Ok(Box::new(VictoriaParkSource {
            name: format!("{} + {}", dr.display(), gps.display()),
            pending: Some((dr, gps, self.on_error, self.options())),
            queue: VecDeque::new(),
        }))
    }

    fn clone_box(&self) -> Box<dyn SourceConfig> {
        Box::new(self.clone())
    }
}

submit_plugin!(
    source,
    VictoriaParkConfig,
    "Victoria Park (ACFR) log: aa3_dr.csv speed/steering as Ackermann readings (rear-left encoder → axle centre) + aa3_gpsx.csv local GPS, merged by time",
    example = VictoriaParkConfig {
        dr: "aa3_mat_as_csv/aa3_dr.csv".into(),
        gps: "aa3_mat_as_csv/aa3_gpsx.csv".into(),
        odometry_channel: default_odometry_channel(),
        gps_channel: default_gps_channel(),
        wheelbase: default_wheelbase(),
        encoder_offset: default_encoder_offset(),
        steering_calibration: [1.05919, 0.00261],
        gps_origin: GpsOrigin::FirstFix,
        until: None,
        withhold: vec![[300.0, 330.0]],
        withheld_channel: default_withheld_channel(),
        on_error: OnError::Fail,
    }
);
