//! Criterion benchmarks of the progressive stream (encode, decode) of armadillo.obj remeshed
//! to level 5, when the shared mesh folder is present.
//! Run: `cargo bench --bench progressive` (figures in BENCHMARKS.md).

use criterion::{Criterion, criterion_group, criterion_main};
use shrinkwrap::kernels::CpuKernels;
use shrinkwrap::progressive::{
    DecodeOptions, EncodeOptions, Hierarchy, Predictor, decode_bytes, encode,
};
use shrinkwrap::{Options, mesh};
use std::path::PathBuf;
use std::time::Duration;

fn progressive(c: &mut Criterion) {
    let dir = std::env::var_os("SHRINKWRAP_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes"));
    let Ok(loaded) = mesh::io::read_mesh(&dir.join("armadillo.obj")) else {
        eprintln!("skipping: armadillo.obj not found in {}", dir.display());
        return;
    };
    let mut opts = Options::default();
    opts.wrap.levels = 5;
    opts.skip_metrics = true;
    let r = shrinkwrap::remesh(loaded.mesh, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    let h = Hierarchy::from_levels(&r.hierarchy.levels).unwrap();
    let mut g = c.benchmark_group("progressive");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for predictor in [Predictor::Loop, Predictor::Butterfly] {
        let opts = EncodeOptions {
            predictor,
            ..Default::default()
        };
        let name = predictor.name();
        g.bench_function(format!("encode_level5/{name}/armadillo.obj"), |b| {
            b.iter(|| encode(&h, &opts).unwrap())
        });
        let bytes = encode(&h, &opts).unwrap().bytes;
        g.bench_function(format!("decode_level5/{name}/armadillo.obj"), |b| {
            b.iter(|| decode_bytes(&bytes, &DecodeOptions::default()).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, progressive);
criterion_main!(benches);
