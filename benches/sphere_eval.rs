//! `sphere_eval` throughput (rays per second), CPU reference (all cores) against the GPU, at
//! 10k, 100k and 1M random queries into M' = an icosphere of 1.3M faces (M: the same
//! connectivity stretched into an ellipsoid). `gpu_kernel` = one dispatch on resident
//! buffers; `gpu_call` = the pipeline's call (queries uploaded, results read back; the BVH is
//! uploaded once per run and cached); `bvh_upload` = uploading that BVH.
//! Run: `cargo bench --bench sphere_eval` (figures in BENCHMARKS.md).

mod common;

use common::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use shrinkwrap::kernels::{self, Kernels, MeshBvh, Vec4};
use shrinkwrap::shapes;
use std::time::Duration;

fn sphere_eval(c: &mut Criterion) {
    let s = shapes::icosphere(8);
    let sphere_bvh = MeshBvh::new(s.positions.iter().map(|&p| to4(p)).collect(), &s.faces);
    let surface: Vec<Vec4> = s
        .positions
        .iter()
        .map(|p| to4(DVec3::new(2.0 * p.x, p.y, 0.5 * p.z)))
        .collect();
    let mut rng = Rng(7);
    let queries: Vec<Vec4> = (0..SIZES[2]).map(|_| to4(rng.unit())).collect();
    let gpu = gpu();
    let mut g = c.benchmark_group("sphere_eval");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    if let Some(gk) = &gpu {
        g.bench_function("bvh_upload", |b| {
            b.iter(|| {
                let fresh = sphere_bvh.clone();
                gk.upload("nodes", &fresh.nodes);
                gk.upload("prims", &fresh.prim_indices);
                gk.upload("vertices", &fresh.vertices);
                gk.upload("faces", &fresh.faces);
                gk.run(&[]).expect("GPU run");
            })
        });
    }
    for n in SIZES {
        let q = &queries[..n];
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("cpu/{n}"), |b| {
            b.iter(|| kernels::sphere_eval(q, &sphere_bvh, &surface))
        });
        let Some(gk) = &gpu else { continue };
        let job = gk
            .sphere_eval_job(q, &sphere_bvh, &surface)
            .expect("fits the device")
            .expect("not empty");
        g.bench_function(format!("gpu_kernel/{n}"), |b| {
            b.iter(|| gk.run(&[&job]).expect("GPU run"))
        });
        g.bench_function(format!("gpu_call/{n}"), |b| {
            b.iter(|| gk.sphere_eval(q, &sphere_bvh, &surface))
        });
    }
    g.finish();
}

criterion_group!(benches, sphere_eval);
criterion_main!(benches);
