//! Criterion benchmarks of the pipeline's stages, on a shape built in code and, when the
//! shared mesh folder is present, on spot.obj and armadillo.obj.
//! Run: `cargo bench --bench stages` (figures in BENCHMARKS.md).

use criterion::{Criterion, criterion_group, criterion_main};
use shrinkwrap::kernels::CpuKernels;
use shrinkwrap::wrap::{Surfaces, WrapOptions};
use shrinkwrap::{TriMesh, base, mesh, shapes, sphere};
use std::path::PathBuf;
use std::time::Duration;

fn inputs() -> Vec<(String, TriMesh)> {
    let mut v = vec![("demo".to_string(), shapes::demo_shape())];
    let dir = std::env::var_os("SHRINKWRAP_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes"));
    for name in ["spot.obj", "armadillo.obj"] {
        if let Ok(l) = mesh::io::read_mesh(&dir.join(name)) {
            if let Ok((m, _)) = mesh::validate::validate(l.mesh) {
                v.push((name.to_string(), m));
            }
        } else {
            eprintln!("skipping {name}: not found in {}", dir.display());
        }
    }
    v
}

fn stages(c: &mut Criterion) {
    let mut g = c.benchmark_group("stages");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    for (name, m) in inputs() {
        g.bench_function(format!("parameterize/{name}"), |b| {
            b.iter(|| sphere::parameterize(&m).unwrap())
        });
        let map = sphere::parameterize(&m).unwrap();
        let surfaces = Surfaces::new(&m, &map.points);
        let eval = |p: &[glam::DVec3]| surfaces.evaluate(&CpuKernels, p);
        g.bench_function(format!("base_mesh/{name}"), |b| {
            b.iter(|| base::build(&m, &map.points, &base::BaseOptions::default(), &eval))
        });
        g.bench_function(format!("base_sampled/{name}"), |b| {
            b.iter(|| {
                base::build_sampled(
                    &m,
                    &map.points,
                    base::SAMPLED_FACES,
                    &base::BaseOptions::default(),
                )
            })
        });
        let bm = base::build(&m, &map.points, &base::BaseOptions::default(), &eval);
        let opts = WrapOptions {
            levels: 5,
            ..Default::default()
        };
        g.bench_function(format!("shrink_wrap_level5/{name}"), |b| {
            b.iter(|| {
                shrinkwrap::wrap::wrap(&CpuKernels, &surfaces, &bm, &opts, &|_, _, _| {}).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
