//! Motion models: priors on how the state evolves between measurements, independent of any
//! sensor. [`constant_velocity`] is the planar constant-velocity model driven by white
//! acceleration noise; [`constant_velocity_factor`] is its pose-only three-state factor and
//! [`plugin`] registers it as the `constant_velocity` motion model.

pub mod constant_velocity;
pub mod constant_velocity_factor;
pub mod plugin;

pub use constant_velocity::ConstantVelocity;
pub use constant_velocity_factor::ConstantVelocityFactor;
