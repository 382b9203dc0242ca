//! `relax` throughput (vertices per second), CPU reference (all cores) against the GPU, at
//! 10k, 100k and 1M vertices (100², 316², 1000² grids on a torus), surface mode with the
//! shape term (the variant the surface levels run).
//! GPU figures: `gpu_kernel` = one dispatch on resident buffers (no upload, no compile, no
//! readback); `gpu_call` = the call the pipeline makes through `Kernels` (upload, dispatch,
//! readback). Pipeline compilation is measured once, as `compile`.
//! Run: `cargo bench --bench relax` (figures in BENCHMARKS.md).

mod common;

use common::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use shrinkwrap::gpu::GpuKernels;
use shrinkwrap::kernels::{self, Kernels, RelaxParams, Vec4, relax::MODE_SURFACE};
use shrinkwrap::{TriMesh, mesh::Topology};
use std::time::Duration;

/// A closed triangulated grid of `w × w` vertices on a torus (every vertex has six
/// neighbours), slightly perturbed: a relaxation input of exactly w² vertices.
fn torus(w: usize, rng: &mut Rng) -> TriMesh {
    let (big, small) = (1.0, 0.4);
    let mut positions = Vec::with_capacity(w * w);
    for i in 0..w {
        for j in 0..w {
            let (u, v) = (
                i as f64 / w as f64 * std::f64::consts::TAU,
                j as f64 / w as f64 * std::f64::consts::TAU,
            );
            let p = DVec3::new(
                (big + small * v.cos()) * u.cos(),
                (big + small * v.cos()) * u.sin(),
                small * v.sin(),
            );
            positions.push(p + 0.1 / w as f64 * rng.unit());
        }
    }
    let id = |i: usize, j: usize| ((i % w) * w + (j % w)) as u32;
    let mut faces = Vec::with_capacity(2 * w * w);
    for i in 0..w {
        for j in 0..w {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(positions, faces)
}

fn relax(c: &mut Criterion) {
    let gpu = gpu();
    let mut g = c.benchmark_group("relax");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    if let Some(gk) = &gpu {
        g.bench_function("compile", |b| {
            b.iter(|| GpuKernels::new(gk.device.clone(), gk.queue.clone(), gk.info.clone()))
        });
    }
    for w in SIZES.map(|n| (n as f64).sqrt().round() as usize) {
        let mut rng = Rng(5);
        let m = torus(w, &mut rng);
        let n = m.positions.len();
        let topo = Topology::new(n, &m.faces);
        let fan = topo.fan(&m.faces);
        let surface: Vec<Vec4> = m.positions.iter().map(|&p| to4(p)).collect();
        let sphere: Vec<Vec4> = m.positions.iter().map(|&p| to4(p.normalize())).collect();
        let normals: Vec<Vec4> = m.vertex_normals().iter().map(|&p| to4(p)).collect();
        let mut density = Vec::new();
        kernels::density(&topo.ring_offsets, &topo.ring, &surface, &mut density);
        let params = RelaxParams {
            vertex_count: n as u32,
            mode: MODE_SURFACE,
            alpha: 0.4,
            shape: 0.3,
        };
        let offsets = &topo.ring_offsets[..];
        g.throughput(Throughput::Elements(n as u64));
        let mut out = Vec::new();
        g.bench_function(format!("cpu/{n}"), |b| {
            b.iter(|| {
                kernels::relax(
                    &params, offsets, &topo.ring, &fan, &surface, &sphere, &density, &normals,
                    &mut out,
                )
            })
        });
        let Some(gk) = &gpu else { continue };
        let job = gk
            .relax_job(
                &params,
                offsets,
                &topo.ring,
                &fan,
                &gk.upload("surface", &surface),
                &gk.upload("sphere", &sphere),
                &density,
                &normals,
            )
            .expect("fits the device");
        g.bench_function(format!("gpu_kernel/{n}"), |b| {
            b.iter(|| gk.run(&[&job]).expect("GPU run"))
        });
        g.bench_function(format!("gpu_call/{n}"), |b| {
            b.iter(|| {
                gk.relax(
                    &params, offsets, &topo.ring, &fan, &surface, &sphere, &density, &normals,
                    &mut out,
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, relax);
criterion_main!(benches);
