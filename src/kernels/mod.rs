//! The heavy loops of the shrink-wrap pipeline, written as compute kernels (Sect. 4 and 7).
//!
//! Each stage has one file here holding its GPU data layouts (`#[repr(C)]` Pod structs that
//! mirror the WGSL structs), and its CPU reference: a per-invocation function that reads like
//! the shader body, run over all invocation ids in parallel. The CPU backend runs exactly these
//! references; the GPU backend ([`crate::gpu`]) dispatches the WGSL kernel of the same name
//! (`shaders/<stage>.wgsl`) over the same buffers, and its dispatch code closes each file.
//! Arithmetic is written in the shader's operation order (glam's scalar `Vec3` matches the
//! WGSL helpers `dot3`, `cross3`, `normalize3`; sums left to right, since lavapipe's compiler
//! rewrites `a + (b ± c)`), so that on lavapipe both give the same bits (`tests/gpu.rs`).
//!
//! - [`relax()`]: density-weighted umbrella relaxation, paper eq. (1), Jacobi style;
//! - [`sphere_eval()`]: F(q') for points q' on the sphere, by a ray from the centre into M'
//!   (a face named in the query is tried first);
//! - [`project()`]: the projection operator P, nearest hit on M along the normal line;
//! - [`walk`]: move a point along M by a tangent displacement, face to face;
//! - [`bvh`]: the BVH layout both ray kernels traverse (an obvhs `Bvh2`, uploaded as is).

pub mod bvh;
pub mod project;
pub mod relax;
pub mod sphere_eval;
pub mod walk;

pub use bvh::{BvhNode, MeshBvh};
pub use project::{ProjectRay, project};
pub use relax::{RelaxParams, density, relax};
pub use sphere_eval::sphere_eval;

use bytemuck::{Pod, Zeroable};

/// A point on a triangle mesh: the face it lies in, barycentric coordinates and position.
/// Mirrors WGSL `struct SurfacePoint` (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SurfacePoint {
    /// Position on the mesh (interpolated from the face's corners).
    pub pos: [f32; 3],
    /// Face index in the original mesh, or [`NO_FACE`] when nothing was found.
    pub face: u32,
    /// Barycentric weights of corners 1 and 2 (corner 0 gets 1 - u - v).
    pub uv: [f32; 2],
    /// Signed ray parameter of the hit (project) or containment score (sphere_eval).
    pub t: f32,
    /// 1 when the query found a face, 0 when it missed.
    pub hit: u32,
}

/// Marks a [`SurfacePoint`] that found no face.
pub const NO_FACE: u32 = u32::MAX;

/// Vertex positions as uploaded: xyz and a padding w (vec3 arrays have 16-byte stride in WGSL).
pub type Vec4 = [f32; 4];

#[inline]
pub(crate) fn v3(a: Vec4) -> glam::Vec3 {
    glam::Vec3::new(a[0], a[1], a[2])
}

#[inline]
pub(crate) fn v4(a: glam::Vec3) -> Vec4 {
    [a.x, a.y, a.z, 0.0]
}

/// f64 points (positions of M, points of the sphere) as uploaded.
pub(crate) fn vec4s(points: &[glam::DVec3]) -> Vec<Vec4> {
    points
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0])
        .collect()
}

/// The kernels a backend provides. The pipeline in [`crate::wrap`] calls only these, so a GPU
/// backend replaces the CPU references without a second pipeline.
pub trait Kernels: Sync {
    /// Human-readable backend name (e.g. "cpu (2 threads)").
    fn name(&self) -> String;
    /// One Jacobi step of `relax` (reads positions on M and sphere pre-images).
    #[allow(clippy::too_many_arguments)]
    fn relax(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &[Vec4],
        sphere: &[Vec4],
        density: &[f32],
        normals: &[Vec4],
        out: &mut Vec<Vec4>,
    );
    /// `density`: average edge length at each vertex, measured on `surface`.
    fn density(&self, ring_offsets: &[u32], ring: &[u32], surface: &[Vec4], out: &mut Vec<f32>);
    /// `sphere_eval`: F(q') for each query.
    fn sphere_eval(
        &self,
        queries: &[Vec4],
        sphere: &MeshBvh,
        surface: &[Vec4],
    ) -> Vec<SurfacePoint>;
    /// `project`: P along each ray.
    fn project(&self, rays: &[ProjectRay], mesh: &MeshBvh) -> Vec<SurfacePoint>;
    /// `walk`: each point moved along M by its displacement. The CPU reference unless a
    /// backend has its own.
    fn walk(
        &self,
        points: &[SurfacePoint],
        disp: &[Vec4],
        mesh: &MeshBvh,
        adjacency: &[[u32; 4]],
    ) -> Vec<SurfacePoint> {
        walk::walk(points, disp, mesh, adjacency)
    }
}

/// The CPU backend: runs the references on all cores (rayon).
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuKernels;

impl Kernels for CpuKernels {
    fn name(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }
    fn relax(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &[Vec4],
        sphere: &[Vec4],
        density: &[f32],
        normals: &[Vec4],
        out: &mut Vec<Vec4>,
    ) {
        relax::relax(
            params,
            ring_offsets,
            ring,
            fan,
            surface,
            sphere,
            density,
            normals,
            out,
        )
    }
    fn density(&self, ring_offsets: &[u32], ring: &[u32], surface: &[Vec4], out: &mut Vec<f32>) {
        relax::density(ring_offsets, ring, surface, out)
    }
    fn sphere_eval(
        &self,
        queries: &[Vec4],
        sphere: &MeshBvh,
        surface: &[Vec4],
    ) -> Vec<SurfacePoint> {
        sphere_eval::sphere_eval(queries, sphere, surface)
    }
    fn project(&self, rays: &[ProjectRay], mesh: &MeshBvh) -> Vec<SurfacePoint> {
        project::project(rays, mesh)
    }
}
