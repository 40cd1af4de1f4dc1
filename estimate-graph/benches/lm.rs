//! Levenberg-Marquardt on intel (SE(2)) and sphere2500 (SE(3)) from the files' vertices: graph
//! building excluded, each sample optimises a fresh copy of the initial graph.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use estimate_graph::{FactorGraph, Initialization, LmParams, io, levenberg_marquardt};

fn path(name: &str) -> String {
    format!("{}/../data/g2o/{name}.g2o", env!("CARGO_MANIFEST_DIR"))
}

fn bench_lm(c: &mut Criterion) {
    let mut group = c.benchmark_group("lm");
    group.sample_size(10);
    for name in ["intel", "sphere2500"] {
        let file = io::read(path(name)).unwrap();
        group.bench_function(name, |b| {
            b.iter_batched(
                || FactorGraph::from_file(&file, Initialization::Auto).unwrap(),
                |mut graph| levenberg_marquardt(&mut graph, &LmParams::default()).unwrap(),
                criterion::BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, bench_lm);
criterion_main!(benches);
