//! Batch and sliding-window backends for `estimate`: factor graphs over manifold-valued
//! variables, Gauss-Newton and Levenberg-Marquardt on the manifold with sparse Cholesky (faer),
//! Riemannian gradient descent (RPGO, Knuth & Barooah) and its Euclidean baseline (EPGO), robust
//! kernels and graduated non-convexity, initialisation, marginal covariances, certification of
//! global optimality, g2o/TORO files and the distributed multi-robot solver.
//!
//! It consumes the factors of `estimate-core` and the groups of `estimate-manifold`; online
//! filters live in `estimate-fusion`, sensor models in `estimate-sensors`.
//!
//! Status: the solvers arrive with the project's graph issue; this crate is empty until then.
