//! estimate-sensors (work in progress).
