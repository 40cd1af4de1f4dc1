//! Motion models: priors on how the state evolves between measurements, independent of any
//! sensor. [`constant_velocity`] is the planar constant-velocity model driven by white
//! acceleration noise.

pub mod constant_velocity;

pub use constant_velocity::ConstantVelocity;
