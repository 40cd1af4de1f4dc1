//! [`LaserScan`]: one planar range scan with its beam geometry, ROS `sensor_msgs/LaserScan`
//! style.

use nalgebra::Point2;

/// One planar range scan: beam `i` points at `angle_min + i · angle_increment` (radians,
/// counter-clockwise from the sensor's x axis, x forward).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LaserScan {
    /// Stamp [s since the log's epoch].
    pub stamp: f64,
    /// Angle of the first beam [rad].
    pub angle_min: f64,
    /// Angle between consecutive beams [rad].
    pub angle_increment: f64,
    /// Smallest valid range [m].
    pub range_min: f64,
    /// Largest valid range [m]; readings at or beyond it mean "no return".
    pub range_max: f64,
    /// The ranges [m], one per beam.
    pub ranges: Vec<f64>,
}

impl LaserScan {
    /// Angle of beam `i` [rad].
    pub fn angle(&self, i: usize) -> f64 {
        self.angle_min + i as f64 * self.angle_increment
    }

    /// Whether a range is a valid return: finite and in `[range_min, range_max)`.
    pub fn is_valid(&self, r: f64) -> bool {
        r.is_finite() && r >= self.range_min && r < self.range_max
    }

    /// The valid returns as 2-D points in the sensor frame (invalid ranges dropped).
    pub fn points(&self) -> Vec<Point2<f64>> {
        self.ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| self.is_valid(**r))
            .map(|(i, r)| {
                let (s, c) = self.angle(i).sin_cos();
                Point2::new(r * c, r * s)
            })
            .collect()
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }

    /// Whether the scan has no beams.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }
}
