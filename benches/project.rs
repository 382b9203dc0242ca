//! `project` throughput (rays per second), CPU reference (all cores) against the GPU, at
//! 10k, 100k and 1M rays onto an ellipsoid of 1.3M faces: each ray starts off the surface
//! near a random vertex, along its normal, within 2% of the diagonal (as the surface
//! relaxation casts them). `gpu_kernel` = one dispatch on resident buffers; `gpu_call` = the
//! pipeline's call (rays uploaded, results read back; the BVH is cached).
//! Run: `cargo bench --bench project` (figures in BENCHMARKS.md).

mod common;

use common::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use shrinkwrap::kernels::{self, Kernels, MeshBvh, ProjectRay};
use shrinkwrap::shapes;
use std::time::Duration;

fn project(c: &mut Criterion) {
    let m = shapes::ellipsoid(DVec3::new(2.0, 1.0, 0.7), 8);
    let bvh = MeshBvh::new(m.positions.iter().map(|&p| to4(p)).collect(), &m.faces);
    let normals = m.vertex_normals();
    let d = m.diagonal();
    let mut rng = Rng(11);
    let rays: Vec<ProjectRay> = (0..SIZES[2])
        .map(|_| {
            let v = ((rng.next() * m.positions.len() as f64) as usize).min(m.positions.len() - 1);
            let o = m.positions[v] + normals[v] * (rng.next() - 0.5) * 0.02 * d;
            ProjectRay {
                origin: [o.x as f32, o.y as f32, o.z as f32, (0.02 * d) as f32],
                dir: to4(normals[v]),
            }
        })
        .collect();
    let gpu = gpu();
    let mut g = c.benchmark_group("project");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for n in SIZES {
        let r = &rays[..n];
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("cpu/{n}"), |b| b.iter(|| kernels::project(r, &bvh)));
        let Some(gk) = &gpu else { continue };
        let job = gk
            .project_job(r, &bvh)
            .expect("fits the device")
            .expect("not empty");
        g.bench_function(format!("gpu_kernel/{n}"), |b| {
            b.iter(|| gk.run(&[&job]).expect("GPU run"))
        });
        g.bench_function(format!("gpu_call/{n}"), |b| b.iter(|| gk.project(r, &bvh)));
    }
    g.finish();
}

criterion_group!(benches, project);
criterion_main!(benches);
