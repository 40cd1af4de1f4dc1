//! estimate-fusion (work in progress).
