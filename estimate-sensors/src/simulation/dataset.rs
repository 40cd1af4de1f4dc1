//! [`SimulatedDataset`]: what a scenario generates — the ground truth and the sensor records in
//! stamp order — and its conversion to the core [`Measurement`]s a pipeline consumes.

use estimate_core::{Measurement, Origin, Trajectory};
use nalgebra::Vector3;

use crate::geodesy::Geodetic;
use crate::gnss::{GnssFix, PositionEnu};
use crate::heading::Heading;
use crate::imu::ImuSample;
use crate::ins::InsPose;
use crate::laser::LaserScan;
use crate::multi_robot::{InterRobotMeasurement, TeamOdometry};
use crate::odometry::ackermann::AckermannReading;
use crate::odometry::diff_drive::WheelReading;
use crate::readers::OdometryPose;

/// One GNSS fix: the noisy position in the scenario's ENU frame and the same point as a WGS-84
/// fix about the scenario's datum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssSample {
    /// East, north, up [m].
    pub enu: Vector3<f64>,
    /// The fix (no covariance: the sensor's configured sigmas describe it).
    pub fix: GnssFix,
    /// The standard deviations used (horizontal, vertical) [m], for the files that carry them.
    pub sigma: (f64, f64),
}

/// The payload of a simulated record.
#[derive(Debug, Clone, PartialEq)]
pub enum SimPayload {
    /// Wheel (or track) displacements since the previous reading of the channel.
    Wheels(WheelReading),
    /// The dead-reckoned odometry pose of an encoder channel (what a robot's ODOM reports).
    OdometryPose(OdometryPose),
    /// A GNSS fix.
    Gnss(GnssSample),
    /// The INS output (Balakirsky et al., eqs. 1-4).
    Ins(InsPose),
    /// A laser scan (`f64::INFINITY` for no return).
    Laser(LaserScan),
    /// One robot's odometry increment in a team scenario.
    TeamOdometry(TeamOdometry),
    /// An inter-robot measurement in a team scenario.
    InterRobot(InterRobotMeasurement),
    /// An IMU sample (body rate and specific force, held until the next sample).
    Imu(ImuSample),
    /// A heading in its sensor's convention.
    Heading(Heading),
    /// An Ackermann speed and steering reading.
    Ackermann(AckermannReading),
}

/// One simulated reading.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRecord {
    /// Stamp [s].
    pub stamp: f64,
    /// The channel (a sensor's `channel`).
    pub channel: String,
    /// The data.
    pub payload: SimPayload,
}

impl SimRecord {
    /// The record as a core [`Measurement`]: wheels → [`WheelReading`], odometry pose →
    /// [`OdometryPose`], GNSS → [`PositionEnu`] (no covariance) or, with `geodetic_gnss`, the
    /// [`GnssFix`], INS → [`InsPose`], laser → [`LaserScan`], team odometry →
    /// [`TeamOdometry`], inter-robot → [`RelativeMeasurement`](crate::relative::RelativeMeasurement)
    /// (the `relative_measurement` sensor's payload), IMU → [`ImuSample`], heading →
    /// [`Heading`], Ackermann → [`AckermannReading`].
    pub fn to_measurement(&self, origin: Origin, geodetic_gnss: bool) -> Measurement {
        let (t, ch) = (self.stamp, self.channel.clone());
        match &self.payload {
            SimPayload::Wheels(r) => Measurement::new(t, ch, origin, *r),
            SimPayload::OdometryPose(p) => Measurement::new(t, ch, origin, *p),
            SimPayload::Gnss(g) if geodetic_gnss => Measurement::new(t, ch, origin, g.fix),
            SimPayload::Gnss(g) => Measurement::new(
                t,
                ch,
                origin,
                PositionEnu {
                    enu: g.enu,
                    covariance: None,
                },
            ),
            SimPayload::Ins(p) => Measurement::new(t, ch, origin, *p),
            SimPayload::Laser(s) => Measurement::new(t, ch, origin, s.clone()),
            SimPayload::TeamOdometry(o) => Measurement::new(t, ch, origin, *o),
            SimPayload::InterRobot(m) => {
                Measurement::new(t, ch, origin, m.to_relative_measurement())
            }
            SimPayload::Imu(s) => Measurement::new(t, ch, origin, *s),
            SimPayload::Heading(h) => Measurement::new(t, ch, origin, *h),
            SimPayload::Ackermann(r) => Measurement::new(t, ch, origin, *r),
        }
    }
}

/// A generated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulatedDataset {
    /// The scenario's `type`.
    pub scenario: String,
    /// The seed it was generated with.
    pub seed: u64,
    /// The ground truth (planar scenarios: SE(2) poses embedded in SE(3)); robot 0's in a team
    /// scenario.
    pub truth: Trajectory,
    /// Every robot's ground truth in a team scenario (robot `i` at index `i`, so `truths[0]`
    /// equals `truth`); empty for single-robot scenarios.
    pub truths: Vec<Trajectory>,
    /// The records, in stamp order; records with equal stamps in sensor order.
    pub records: Vec<SimRecord>,
    /// The WGS-84 origin of the ENU frame, when a GNSS is simulated.
    pub datum: Option<Geodetic>,
}

impl SimulatedDataset {
    /// A dataset from per-sensor record lists (in scenario order), merged by stamp; equal stamps
    /// keep the sensor order (encoders before the fixes of the same instant, so the state of a
    /// fix is already on the odometry chain).
    pub fn merge(
        scenario: &str,
        seed: u64,
        truth: Trajectory,
        per_sensor: Vec<Vec<SimRecord>>,
        datum: Option<Geodetic>,
    ) -> Self {
        let mut records: Vec<(usize, SimRecord)> = per_sensor
            .into_iter()
            .enumerate()
            .flat_map(|(i, v)| v.into_iter().map(move |r| (i, r)))
            .collect();
        records.sort_by(|a, b| a.1.stamp.total_cmp(&b.1.stamp).then(a.0.cmp(&b.0)));
        Self {
            scenario: scenario.to_owned(),
            seed,
            truth,
            truths: Vec::new(),
            records: records.into_iter().map(|(_, r)| r).collect(),
            datum,
        }
    }

    /// The same dataset with one truth per robot (see [`Self::truths`]).
    #[must_use]
    pub fn with_truths(mut self, truths: Vec<Trajectory>) -> Self {
        self.truths = truths;
        self
    }

    /// The records of one channel, in order.
    pub fn channel<'a>(&'a self, channel: &'a str) -> impl Iterator<Item = &'a SimRecord> + 'a {
        self.records.iter().filter(move |r| r.channel == channel)
    }

    /// The channels, in order of first appearance.
    pub fn channels(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for r in &self.records {
            if !out.contains(&r.channel) {
                out.push(r.channel.clone());
            }
        }
        out
    }
}
