//! With the `sdp` feature, links the system BLAS/LAPACK (OpenBLAS by default) that clarabel's
//! PSD cone calls; `ESTIMATE_BLAS_LIB` names another library (e.g. `lapack` + `blas` users can
//! set `ESTIMATE_BLAS_LIB=lapack,blas`).

fn main() {
    println!("cargo:rerun-if-env-changed=ESTIMATE_BLAS_LIB");
    if std::env::var_os("CARGO_FEATURE_SDP").is_some() {
        let libs = std::env::var("ESTIMATE_BLAS_LIB").unwrap_or_else(|_| "openblas".to_owned());
        for lib in libs.split(',').filter(|l| !l.is_empty()) {
            println!("cargo:rustc-link-lib={lib}");
        }
    }
}
