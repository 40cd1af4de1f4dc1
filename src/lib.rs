//! The estimate facade.
