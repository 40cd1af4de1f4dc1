//! The column mapping of an IMU CSV (`payload = { kind = "imu", ... }` of the `csv` source).

use nalgebra::Vector3;

use super::ImuSample;
use crate::readers::ReaderError;
use crate::readers::csv::{CsvTable, Stamped};

fn one() -> f64 {
    1.0
}

/// Column names and unit scales of an IMU CSV: a stamp, three angular-rate and three
/// specific-force columns (body frame).
///
/// ```toml
/// [[sources]]
/// type = "csv"
/// path = "IMU_1.csv"
/// channel = "imu"
/// payload = { kind = "imu", stamp = "time", gyro = ["Gyr_X", "Gyr_Y", "Gyr_Z"],
///             accel = ["Acc_X", "Acc_Y", "Acc_Z"], gyro_scale = 0.017453292519943295 }
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvImuColumns {
    /// Stamp column.
    pub stamp: String,
    /// Multiplier taking the stamp column to seconds (default 1).
    #[serde(default = "one")]
    pub stamp_scale: f64,
    /// Angular-rate columns `x, y, z`.
    pub gyro: [String; 3],
    /// Specific-force columns `x, y, z`.
    pub accel: [String; 3],
    /// Multiplier taking the rate columns to rad/s (default 1; `π/180` for deg/s).
    #[serde(default = "one")]
    pub gyro_scale: f64,
    /// Multiplier taking the force columns to m/s² (default 1; `9.80665` for g).
    #[serde(default = "one")]
    pub accel_scale: f64,
}

impl CsvImuColumns {
    /// The columns of the ANSFL quadrotor logs (`time`, `Gyr_*` in deg/s, `Acc_*` in m/s²).
    #[must_use]
    pub fn ansfl() -> Self {
        Self {
            stamp: "time".into(),
            stamp_scale: 1.0,
            gyro: ["Gyr_X".into(), "Gyr_Y".into(), "Gyr_Z".into()],
            accel: ["Acc_X".into(), "Acc_Y".into(), "Acc_Z".into()],
            gyro_scale: core::f64::consts::PI / 180.0,
            accel_scale: 1.0,
        }
    }

    /// The samples of a table.
    ///
    /// # Errors
    /// [`ReaderError::Parse`] naming the file, line and column of a missing column or a
    /// malformed number (a non-finite or zero scale is reported against the header line).
    ///
    /// # Example
    /// ```
    /// use estimate_sensors::imu::CsvImuColumns;
    /// use estimate_sensors::readers::csv::{CsvOptions, CsvTable};
    /// let text = "time,Euler_X,Euler_Y,Euler_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n\
    ///             0.0,0,0,0,0.1,0.2,9.8,180,0,0\n";
    /// let mut table = CsvTable::parse(text, "imu.csv", &CsvOptions::default())?;
    /// let samples = CsvImuColumns::ansfl().read(&mut table)?;
    /// assert!((samples[0].value.gyro.x - std::f64::consts::PI).abs() < 1e-12);
    /// assert_eq!(samples[0].value.accel.z, 9.8);
    /// # Ok::<(), estimate_sensors::readers::ReaderError>(())
    /// ```
    pub fn read(&self, table: &mut CsvTable) -> Result<Vec<Stamped<ImuSample>>, ReaderError> {
        table.check_scales(&[
            ("stamp_scale", self.stamp_scale),
            ("gyro_scale", self.gyro_scale),
            ("accel_scale", self.accel_scale),
        ])?;
        let st = table.column(&self.stamp)?;
        let g = [
            table.column(&self.gyro[0])?,
            table.column(&self.gyro[1])?,
            table.column(&self.gyro[2])?,
        ];
        let a = [
            table.column(&self.accel[0])?,
            table.column(&self.accel[1])?,
            table.column(&self.accel[2])?,
        ];
        table.map_rows(|t, row| {
            let mut gyro = Vector3::zeros();
            let mut accel = Vector3::zeros();
            for i in 0..3 {
                gyro[i] = t.number(row, g[i], &self.gyro[i])? * self.gyro_scale;
                accel[i] = t.number(row, a[i], &self.accel[i])? * self.accel_scale;
            }
            Ok(Stamped {
                stamp: t.number(row, st, &self.stamp)? * self.stamp_scale,
                line: row.line,
                value: ImuSample { gyro, accel },
            })
        })
    }
}
