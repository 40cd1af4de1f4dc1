//! 2-D laser range scans: the [`LaserScan`] type (a typed measurement payload) and its
//! conversion to points in the sensor frame.

pub mod scan;

pub use scan::LaserScan;
