//! Kernel `walk`: move a point of M along a tangent displacement without leaving M, crossing
//! from face to face and unfolding the remaining displacement over each crossed edge (a
//! straightest path on the polyhedral surface).
//!
//! Our addition to Sect. 4. The paper's projection P moves a relaxed vertex back onto M along
//! its normal; near thin parts and deep folds that line can meet another sheet of M, or miss.
//! A walk cannot jump between sheets: it is the fallback the pipeline uses when P's hit
//! disagrees with it (see `wrap`). It also gives exact pre-images, since it ends in a face of
//! M with barycentric coordinates.
//!
//! Buffers, in binding order: `points` (start points), `disp` (xyz: displacement, w unused),
//! M's `vertices` and `faces`, and `adjacency` (for each face, the face across the edge
//! opposite each corner).

use super::{MeshBvh, NO_FACE, SurfacePoint, Vec4, sphere_eval::interpolate, v3};
use rayon::prelude::*;

/// Most faces one walk may cross before it stops where it is.
pub const MAX_CROSSINGS: u32 = 512;

/// For each face, the face across the edge opposite each corner (`NO_FACE` on a boundary);
/// w unused. M is closed, so every entry is set.
pub fn adjacency(faces: &[[u32; 4]]) -> Vec<[u32; 4]> {
    let mut by_edge = std::collections::HashMap::with_capacity(faces.len() * 3);
    for (f, t) in faces.iter().enumerate() {
        for k in 0..3 {
            by_edge.insert((t[(k + 1) % 3], t[(k + 2) % 3]), f as u32);
        }
    }
    faces
        .par_iter()
        .map(|t| {
            let mut out = [NO_FACE; 4];
            for k in 0..3 {
                // The neighbour holds the same edge the other way round.
                if let Some(&g) = by_edge.get(&(t[(k + 2) % 3], t[(k + 1) % 3])) {
                    out[k] = g;
                }
            }
            out
        })
        .collect()
}

/// One invocation of `walk`: where point `id` ends after walking `disp[id]` on M. `t` holds
/// the length walked; `hit` is 1 when the whole displacement was walked.
#[inline]
pub fn walk_invocation(
    id: usize,
    points: &[SurfacePoint],
    disp: &[Vec4],
    mesh: &MeshBvh,
    adjacency: &[[u32; 4]],
) -> SurfacePoint {
    let start = points[id];
    let mut face = start.face;
    let mut b = [1.0 - start.uv[0] - start.uv[1], start.uv[0], start.uv[1]];
    let mut d = v3(disp[id]);
    let mut walked = 0.0f32;
    let mut done = false;
    let mut crossings = 0u32;
    while crossings < MAX_CROSSINGS {
        let [a, bb, c] = mesh.triangle(face);
        let e1 = bb - a;
        let e2 = c - a;
        let n = e1.cross(e2);
        let nn = n.dot(n);
        if nn <= 0.0 {
            break;
        }
        // The displacement in this face's plane, as a change of barycentric weights.
        d -= n * (n.dot(d) / nn);
        let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let (r1, r2) = (d.dot(e1), d.dot(e2));
        let det = d11 * d22 - d12 * d12;
        if det <= 0.0 {
            break;
        }
        let db1 = (d22 * r1 - d12 * r2) / det;
        let db2 = (d11 * r2 - d12 * r1) / det;
        let db = [-db1 - db2, db1, db2];
        // The first edge the segment leaves through, if any.
        let mut t_exit = 1.0f32;
        let mut exit = 3usize;
        for k in 0..3 {
            if db[k] < 0.0 {
                let t = (b[k] / -db[k]).max(0.0);
                if t < t_exit {
                    t_exit = t;
                    exit = k;
                }
            }
        }
        if exit == 3 {
            for k in 0..3 {
                b[k] += db[k];
            }
            walked += d.length();
            done = true;
            break;
        }
        for k in 0..3 {
            b[k] += db[k] * t_exit;
        }
        b[exit] = 0.0;
        walked += d.length() * t_exit;
        d *= 1.0 - t_exit;
        let next = adjacency[face as usize][exit];
        if next == NO_FACE {
            break;
        }
        // Cross the edge (p, q) opposite corner `exit`: keep the component along the edge,
        // turn the rest into the next face's plane, pointing away from the edge.
        let f = mesh.faces[face as usize];
        let (ip, iq) = ((exit + 1) % 3, (exit + 2) % 3);
        let (vp, vq) = (f[ip], f[iq]);
        let s = b[ip] + b[iq];
        let s_q = if s > 0.0 { b[iq] / s } else { 0.5 };
        let g = mesh.faces[next as usize];
        let [ga, gb, gc] = mesh.triangle(next);
        let gp = [ga, gb, gc];
        let mut nb = [0.0f32; 3];
        let mut far = 0usize;
        for k in 0..3 {
            if g[k] == vp {
                nb[k] = 1.0 - s_q;
            } else if g[k] == vq {
                nb[k] = s_q;
            } else {
                far = k;
            }
        }
        let pp = v3(mesh.vertices[vp as usize]);
        let pq = v3(mesh.vertices[vq as usize]);
        let e = (pq - pp).normalize_or_zero();
        let along = e.dot(d);
        let across = (d - e * along).length();
        let gn = (gb - ga).cross(gc - ga);
        let mut m = gn.cross(e).normalize_or_zero();
        if m.dot(gp[far] - pp) < 0.0 {
            m = -m;
        }
        d = e * along + m * across;
        b = nb;
        face = next;
        crossings += 1;
        if d.length_squared() == 0.0 {
            done = true;
            break;
        }
    }
    let (pos, uv) = interpolate(&mesh.vertices, mesh.faces[face as usize], b[1], b[2]);
    SurfacePoint {
        pos,
        face,
        uv,
        t: walked,
        hit: done as u32,
    }
}

/// CPU reference of the `walk` dispatch: one invocation per point, all cores.
pub fn walk(
    points: &[SurfacePoint],
    disp: &[Vec4],
    mesh: &MeshBvh,
    adjacency: &[[u32; 4]],
) -> Vec<SurfacePoint> {
    let mut out = Vec::new();
    (0..points.len())
        .into_par_iter()
        .map(|id| walk_invocation(id, points, disp, mesh, adjacency))
        .collect_into_vec(&mut out);
    out
}
