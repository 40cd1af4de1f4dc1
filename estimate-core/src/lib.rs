//! estimate-core (work in progress).
