//! Kernel `project`: the projection operator P of the paper (Sect. 4): move a point onto M
//! along its normal line, both ways, taking the nearest hit.
//!
//! Rules shared with the GPU: only hits on faces that face the same way as the ray's normal
//! count (a hit on a back-facing sheet is the other side of a thin part, never the surface the
//! vertex belongs to); hits farther than the ray's own limit `origin.w` are ignored (a jump);
//! ties go to the smaller face index. A miss returns `hit = 0`, and the pipeline then falls
//! back to its sphere-domain position (see `wrap`).

use super::{
    MeshBvh, NO_FACE, SurfacePoint,
    bvh::for_each_leaf_on_ray,
    sphere_eval::{interpolate, intersect_triangle},
    v3,
};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

/// A projection query. Mirrors WGSL `struct ProjectRay` (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ProjectRay {
    /// xyz: the point to project; w: the largest distance it may move.
    pub origin: [f32; 4],
    /// xyz: unit normal direction; w unused.
    pub dir: [f32; 4],
}

/// Barycentric slack that lets a ray through a shared edge hit one of its faces.
pub const EDGE_EPS: f32 = 1e-5;

/// One invocation of `project`.
#[inline]
pub fn project_invocation(id: usize, rays: &[ProjectRay], mesh: &MeshBvh) -> SurfacePoint {
    let o = v3(rays[id].origin);
    let d = v3(rays[id].dir);
    let tmax = rays[id].origin[3];
    let mut best_face = NO_FACE;
    let mut best_t = f32::INFINITY;
    let mut best_u = 0.0f32;
    let mut best_v = 0.0f32;
    for_each_leaf_on_ray(mesh, o, d, -tmax, tmax, |face| {
        let [a, b, c] = mesh.triangle(face);
        let (t, u, v, det) = intersect_triangle(o, d, a, b, c);
        // det = -d·n < 0: the face's normal points along d (it faces the way the vertex does).
        if det < 0.0
            && u >= -EDGE_EPS
            && v >= -EDGE_EPS
            && u + v <= 1.0 + EDGE_EPS
            && t.abs() <= tmax
            && (t.abs() < best_t.abs() || (t.abs() == best_t.abs() && face < best_face))
        {
            best_t = t;
            best_face = face;
            best_u = u;
            best_v = v;
        }
        // A face hit farther away cannot win.
        if best_face == NO_FACE {
            tmax
        } else {
            best_t.abs()
        }
    });
    if best_face == NO_FACE {
        return SurfacePoint {
            face: NO_FACE,
            ..Default::default()
        };
    }
    let (pos, uv) = interpolate(
        &mesh.vertices,
        mesh.faces[best_face as usize],
        best_u,
        best_v,
    );
    SurfacePoint {
        pos,
        face: best_face,
        uv,
        t: best_t,
        hit: 1,
    }
}

/// CPU reference of the `project` dispatch: one invocation per ray, all cores.
pub fn project(rays: &[ProjectRay], mesh: &MeshBvh) -> Vec<SurfacePoint> {
    let mut out = Vec::new();
    (0..rays.len())
        .into_par_iter()
        .map(|id| project_invocation(id, rays, mesh))
        .collect_into_vec(&mut out);
    out
}

// ---- GPU dispatch (shaders/project.wgsl) -----------------------------------------------------

use crate::gpu::{GpuFailure, GpuKernels, Job};

impl GpuKernels {
    /// Record `project` over `rays` (uploaded now; the BVH is uploaded once and cached).
    /// `None` when there is nothing to dispatch (no rays or no faces).
    pub fn project_job(
        &self,
        rays: &[ProjectRay],
        mesh: &MeshBvh,
    ) -> Result<Option<Job>, GpuFailure> {
        if rays.is_empty() || mesh.nodes.is_empty() {
            return Ok(None);
        }
        let bvh = self.bvh_buffers(mesh)?;
        let job = self.ray_job(
            &self.pipelines.project,
            ["rays", "project out"],
            rays,
            &bvh,
            &[],
        )?;
        Ok(Some(job))
    }
}
