//! Kernel `sphere_eval`: evaluate the parameterization F at points q' of the unit sphere
//! (paper Sect. 6, "evaluating F(q')").
//!
//! The ray from the centre through q' meets exactly one flat triangle of M' (M' is star-shaped
//! about the centre when no triangle is flipped). Its barycentric coordinates, applied to the
//! same triangle of M, give F(q'). Near edges, rounding may leave q' slightly outside every
//! candidate; the kernel keeps the candidate whose smallest barycentric weight is largest (the
//! "containment score"), and clamps the weights onto the triangle, so every result lies on M.

use super::{MeshBvh, NO_FACE, SurfacePoint, Vec4, bvh::for_each_leaf_on_ray, v3};
use glam::Vec3;
use rayon::prelude::*;

/// Möller–Trumbore without culling: (t, u, v, det) of the line `o + t d` against (a, b, c).
#[inline]
pub fn intersect_triangle(o: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (f32, f32, f32, f32) {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    let t = e2.dot(q) * inv;
    (t, u, v, det)
}

/// Clamp barycentric (u, v) onto the triangle and interpolate the corners of `face` in `mesh`.
#[inline]
pub fn interpolate(verts: &[Vec4], face: [u32; 4], u: f32, v: f32) -> ([f32; 3], [f32; 2]) {
    let (mut u, mut v) = (u.max(0.0), v.max(0.0));
    let s = u + v;
    if s > 1.0 {
        u /= s;
        v /= s;
    }
    let w = 1.0 - u - v;
    let a = v3(verts[face[0] as usize]);
    let b = v3(verts[face[1] as usize]);
    let c = v3(verts[face[2] as usize]);
    let p = a * w + b * u + c * v;
    ([p.x, p.y, p.z], [u, v])
}

/// One invocation of `sphere_eval`: query `id` against the BVH of M' (`sphere`), evaluated on
/// the vertices of M (`surface`, same faces).
#[inline]
pub fn sphere_eval_invocation(
    id: usize,
    queries: &[Vec4],
    sphere: &MeshBvh,
    surface: &[Vec4],
) -> SurfacePoint {
    let q = v3(queries[id]);
    let origin = Vec3::ZERO;
    let mut best_face = NO_FACE;
    let mut best_score = f32::NEG_INFINITY;
    let mut best_u = 0.0f32;
    let mut best_v = 0.0f32;
    for_each_leaf_on_ray(sphere, origin, q, 0.0, 4.0, |face| {
        let [a, b, c] = sphere.triangle(face);
        let (t, u, v, det) = intersect_triangle(origin, q, a, b, c);
        // det = -d·n: the ray leaves the centre and meets M' from inside (outward normal).
        if det < 0.0 && t > 0.0 {
            let score = u.min(v).min(1.0 - u - v);
            if score > best_score || (score == best_score && face < best_face) {
                best_score = score;
                best_face = face;
                best_u = u;
                best_v = v;
            }
        }
    });
    if best_face == NO_FACE {
        return SurfacePoint {
            face: NO_FACE,
            ..Default::default()
        };
    }
    let (pos, uv) = interpolate(surface, sphere.faces[best_face as usize], best_u, best_v);
    SurfacePoint {
        pos,
        face: best_face,
        uv,
        t: best_score,
        hit: 1,
    }
}

/// CPU reference of the `sphere_eval` dispatch: one invocation per query, all cores.
pub fn sphere_eval(queries: &[Vec4], sphere: &MeshBvh, surface: &[Vec4]) -> Vec<SurfacePoint> {
    let mut out = Vec::new();
    (0..queries.len())
        .into_par_iter()
        .map(|id| sphere_eval_invocation(id, queries, sphere, surface))
        .collect_into_vec(&mut out);
    out
}

// ---- GPU dispatch (shaders/sphere_eval.wgsl) -------------------------------------------------

use crate::gpu::{GpuFailure, GpuKernels, Job};

impl GpuKernels {
    /// Record `sphere_eval` over `queries` (uploaded now; the BVH and `surface` are uploaded
    /// once and cached). `None` when there is nothing to dispatch (no queries or no faces).
    pub fn sphere_eval_job(
        &self,
        queries: &[Vec4],
        sphere: &MeshBvh,
        surface: &[Vec4],
    ) -> Result<Option<Job>, GpuFailure> {
        if queries.is_empty() || sphere.nodes.is_empty() {
            return Ok(None);
        }
        let bvh = self.bvh_buffers(sphere)?;
        let surface = self.cached_surface(surface)?;
        let job = self.ray_job(
            &self.pipelines.sphere_eval,
            ["queries", "sphere_eval out"],
            queries,
            &bvh,
            &[&surface],
        )?;
        Ok(Some(job))
    }
}
