//! Batch and sliding-window backends for `estimate`: factor graphs over manifold-valued
//! variables, Gauss-Newton and Levenberg-Marquardt on the manifold with sparse Cholesky (faer),
//! g2o/TORO files.
//!
//! It consumes the factors of `estimate-core` and the groups of `estimate-manifold`; online
//! filters live in `estimate-fusion`, sensor models in `estimate-sensors`.

pub mod io;
pub mod linear;
