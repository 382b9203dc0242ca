//! Kernel `sphere_eval`: evaluate the parameterization F at points q' of the unit sphere
//! (paper Sect. 6, "evaluating F(q')").
//!
//! The ray from the centre through q' meets exactly one flat triangle of M' (M' is star-shaped
//! about the centre when no triangle is flipped). Its barycentric coordinates, applied to the
//! same triangle of M, give F(q'). Near edges, rounding may leave q' slightly outside every
//! candidate; the kernel keeps the candidate whose smallest barycentric weight is largest (the
//! "containment score"), and clamps the weights onto the triangle, so every result lies on M.
//!
//! A query may name the face where it is expected ([`hinted`]: most queries are a vertex's
//! pre-image moved a little). When that face holds it well inside, the ray meets no other face
//! and the traversal is skipped; the answer is the same bits either way. A hinted query with
//! a wrong hint ends its traversal at the first face that holds it that well, for the same
//! reason. A query without a hint takes the whole traversal: it may be asked of a mesh whose
//! faces overlap (the sphere image of S, where S folds), and the best score decides there.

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

/// The reach that cuts nothing (the segment is [0, 4]); `HUGE` in the shaders.
const NO_CUT: f32 = 1e30;

/// Smallest barycentric weight at which a query inside its hinted face is answered without the
/// BVH. The faces of M' do not overlap (no flips), so no other face holds a point this far
/// inside one: the answer is the one the traversal gives.
pub const HINT_MARGIN: f32 = 1e-3;

/// The `w` of a query that hints face `face` of M' (where the answer is expected: the face a
/// point held before it moved). A query with `w = 0` has no hint.
#[inline]
pub fn hinted(q: Vec3, face: u32) -> Vec4 {
    [
        q.x,
        q.y,
        q.z,
        if face == NO_FACE {
            0.0
        } else {
            face as f32 + 1.0
        },
    ]
}

/// The face of M' that holds a query best so far: the largest smallest barycentric weight
/// (the "containment score"), the lower index among equals.
struct Best {
    face: u32,
    score: f32,
    u: f32,
    v: f32,
}

impl Best {
    const NONE: Best = Best {
        face: NO_FACE,
        score: f32::NEG_INFINITY,
        u: 0.0,
        v: 0.0,
    };

    #[inline]
    fn visit(&mut self, sphere: &MeshBvh, q: Vec3, face: u32) {
        let [a, b, c] = sphere.triangle(face);
        let (t, u, v, det) = intersect_triangle(Vec3::ZERO, q, a, b, c);
        // det = -d·n: the ray leaves the centre and meets M' from inside (outward normal).
        if det < 0.0 && t > 0.0 {
            let score = u.min(v).min(1.0 - u - v);
            if score > self.score || (score == self.score && face < self.face) {
                *self = Best { face, score, u, v };
            }
        }
    }

    /// The traversal's reach (see [`for_each_leaf_on_ray`]): for a hinted query, nothing
    /// more once a face holds it by [`HINT_MARGIN`] (no other face can: a hint says that the
    /// faces do not overlap); otherwise the whole segment.
    #[inline]
    fn reach(&self, has_hint: bool) -> f32 {
        if has_hint && self.score >= HINT_MARGIN {
            -1.0
        } else {
            NO_CUT
        }
    }
}

/// One invocation of `sphere_eval`: query `id` against the BVH of M' (`sphere`), evaluated on
/// the vertices of M (`surface`, same faces). A query whose `w` hints a face ([`hinted`]) that
/// holds it by at least [`HINT_MARGIN`] skips the traversal; with a wrong hint it ends the
/// traversal at the first face that holds it that well; a query without a hint takes the
/// whole traversal.
#[inline]
pub fn sphere_eval_invocation(
    id: usize,
    queries: &[Vec4],
    sphere: &MeshBvh,
    surface: &[Vec4],
) -> SurfacePoint {
    let q = v3(queries[id]);
    let hint = queries[id][3];
    let has_hint = hint >= 1.0;
    let mut best = Best::NONE;
    if has_hint && hint as u32 - 1 < sphere.faces.len() as u32 {
        best.visit(sphere, q, hint as u32 - 1);
    }
    if best.score < HINT_MARGIN {
        best = Best::NONE;
        for_each_leaf_on_ray(sphere, Vec3::ZERO, q, 0.0, 4.0, |face| {
            best.visit(sphere, q, face);
            best.reach(has_hint)
        });
    }
    let Best {
        face: best_face,
        score: best_score,
        u: best_u,
        v: best_v,
    } = best;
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
