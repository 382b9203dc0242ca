//! Closest point on a triangle mesh.
//!
//! The triangles' bounding boxes (f32, padded outward so that rounding can never exclude a
//! triangle) go into an obvhs [`Bvh2`]; the query walks `bvh.nodes` with an explicit stack,
//! nearer child first, pruning subtrees whose box is farther than the best hit so far. The
//! point-triangle test is exact f64 arithmetic after Ericson, *Real-Time Collision Detection*
//! (2005), Sect. 5.1.5, so a query returns the same distance as a brute-force loop.

use crate::mesh::TriMesh;
use glam::{DVec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use std::time::Duration;

/// Result of a closest-point query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Index of the closest face.
    pub face: u32,
    /// The closest point on that face.
    pub point: DVec3,
    /// Euclidean distance from the query point to `point`.
    pub dist: f64,
    /// Barycentric coordinates of `point` with respect to the face's corners, in face order.
    pub bary: [f64; 3],
}

/// A closest-point-on-surface query structure over one mesh.
pub struct ClosestPoint {
    tris: Vec<[DVec3; 3]>,
    bvh: Bvh2,
}

/// Round an f64 box outward to f32.
fn padded_aabb(lo: DVec3, hi: DVec3) -> Aabb {
    let down = |x: f64| {
        let y = x as f32;
        if (y as f64) > x { y.next_down() } else { y }
    };
    let up = |x: f64| {
        let y = x as f32;
        if (y as f64) < x { y.next_up() } else { y }
    };
    // One more ulp each way on top of the exact outward rounding, for good measure.
    Aabb {
        min: Vec3A::new(
            down(lo.x).next_down(),
            down(lo.y).next_down(),
            down(lo.z).next_down(),
        ),
        max: Vec3A::new(up(hi.x).next_up(), up(hi.y).next_up(), up(hi.z).next_up()),
    }
}

#[inline]
fn box_dist2(aabb: &Aabb, p: DVec3) -> f64 {
    let lo = DVec3::new(aabb.min.x as f64, aabb.min.y as f64, aabb.min.z as f64);
    let hi = DVec3::new(aabb.max.x as f64, aabb.max.y as f64, aabb.max.z as f64);
    let d = (lo - p).max(p - hi).max(DVec3::ZERO);
    d.length_squared()
}

impl ClosestPoint {
    /// Build the query structure. Panics if the mesh has no faces.
    pub fn new(mesh: &TriMesh) -> Self {
        assert!(
            !mesh.faces.is_empty(),
            "ClosestPoint::new: the mesh has no faces; give it at least one triangle"
        );
        let tris: Vec<[DVec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.corners(f)).collect();
        let aabbs: Vec<Aabb> = tris
            .iter()
            .map(|[a, b, c]| padded_aabb(a.min(*b).min(*c), a.max(*b).max(*c)))
            .collect();
        let bvh = obvhs::bvh2::builder::build_bvh2(
            &aabbs,
            obvhs::BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        Self { tris, bvh }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Always false: construction requires at least one triangle.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The closest point on the mesh to `p`.
    pub fn query(&self, p: DVec3) -> Hit {
        self.query_with_hint(p, None)
    }

    /// As [`query`](Self::query), seeding the search with face `hint` (e.g. the answer for a
    /// nearby point). The result is the same, only faster when the hint is good.
    pub fn query_with_hint(&self, p: DVec3, hint: Option<u32>) -> Hit {
        let mut best = Hit {
            face: u32::MAX,
            point: DVec3::NAN,
            dist: f64::INFINITY,
            bary: [f64::NAN; 3],
        };
        let mut best_d2 = f64::INFINITY;
        let consider = |f: u32, best: &mut Hit, best_d2: &mut f64| {
            let [a, b, c] = self.tris[f as usize];
            let (q, bary) = closest_point_on_triangle(p, a, b, c);
            let d2 = (p - q).length_squared();
            if d2 < *best_d2 || best.face == u32::MAX {
                *best_d2 = d2;
                *best = Hit {
                    face: f,
                    point: q,
                    dist: 0.0,
                    bary,
                };
            }
        };
        if let Some(h) = hint.filter(|&h| (h as usize) < self.tris.len()) {
            consider(h, &mut best, &mut best_d2);
        }

        let nodes = &self.bvh.nodes;
        let prims = &self.bvh.primitive_indices;
        // (node, squared distance to its box); the tree depth is small, 64 is plenty but the
        // Vec grows if ever needed.
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        stack.push((0, box_dist2(&nodes[0].aabb, p)));
        while let Some((ni, nd2)) = stack.pop() {
            if nd2 > best_d2 {
                continue;
            }
            let node = &nodes[ni as usize];
            if node.prim_count > 0 {
                let s = node.first_index as usize;
                for &f in &prims[s..s + node.prim_count as usize] {
                    consider(f, &mut best, &mut best_d2);
                }
            } else {
                let l = node.first_index;
                let r = l + 1;
                let dl = box_dist2(&nodes[l as usize].aabb, p);
                let dr = box_dist2(&nodes[r as usize].aabb, p);
                // Push the farther first so the nearer is popped first.
                let (near, dn, far, df) = if dl <= dr {
                    (l, dl, r, dr)
                } else {
                    (r, dr, l, dl)
                };
                if df <= best_d2 {
                    stack.push((far, df));
                }
                if dn <= best_d2 {
                    stack.push((near, dn));
                }
            }
        }
        best.dist = best_d2.sqrt();
        best
    }

    /// Brute-force reference: the closest point found by testing every triangle.
    pub fn query_brute_force(&self, p: DVec3) -> Hit {
        let mut best = Hit {
            face: u32::MAX,
            point: DVec3::NAN,
            dist: f64::INFINITY,
            bary: [f64::NAN; 3],
        };
        let mut best_d2 = f64::INFINITY;
        for (f, &[a, b, c]) in self.tris.iter().enumerate() {
            let (q, bary) = closest_point_on_triangle(p, a, b, c);
            let d2 = (p - q).length_squared();
            if d2 < best_d2 {
                best_d2 = d2;
                best = Hit {
                    face: f as u32,
                    point: q,
                    dist: 0.0,
                    bary,
                };
            }
        }
        best.dist = best_d2.sqrt();
        best
    }
}

/// Closest point to `p` on the segment `a`–`b`, and its parameter (0 at `a`).
fn closest_on_segment(p: DVec3, a: DVec3, b: DVec3) -> (DVec3, f64) {
    let ab = b - a;
    let l2 = ab.length_squared();
    if l2 <= 0.0 {
        return (a, 0.0);
    }
    let t = ((p - a).dot(ab) / l2).clamp(0.0, 1.0);
    (a + ab * t, t)
}

/// Exact closest point to `p` on triangle `abc` and its barycentric coordinates (Ericson,
/// Sect. 5.1.5: Voronoi regions of vertices, then edges, then the face). A degenerate
/// (zero-area) triangle falls back to the closest of its three edges.
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, [f64; 3]) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 && d1 - d3 > 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, [1.0 - v, v, 0.0]);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 && d2 - d6 > 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 && (d4 - d3) + (d5 - d6) > 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, [0.0, 1.0 - w, w]);
    }
    let sum = va + vb + vc;
    if sum > 0.0 && sum.is_finite() {
        let v = vb / sum;
        let w = vc / sum;
        return (a + ab * v + ac * w, [1.0 - v - w, v, w]);
    }
    // Degenerate triangle: best of the three edges.
    let (qab, tab) = closest_on_segment(p, a, b);
    let (qbc, tbc) = closest_on_segment(p, b, c);
    let (qca, tca) = closest_on_segment(p, c, a);
    let cands = [
        (qab, [1.0 - tab, tab, 0.0]),
        (qbc, [0.0, 1.0 - tbc, tbc]),
        (qca, [tca, 0.0, 1.0 - tca]),
    ];
    let mut best = cands[0];
    for cand in &cands[1..] {
        if (p - cand.0).length_squared() < (p - best.0).length_squared() {
            best = *cand;
        }
    }
    best
}
