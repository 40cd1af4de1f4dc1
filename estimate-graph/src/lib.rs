//! estimate-graph (work in progress).
