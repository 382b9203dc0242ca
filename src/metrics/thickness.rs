//! Thin parts of M against the size of a base patch (our addition; not in the paper).
//!
//! Subdivision connectivity puts the same regular grid in every base patch, so a triangle of
//! S_m is shaped like the patch it lies in. With near equal patch areas (the paper's Sect. 6
//! goal), a patch of a base with F0 faces has the size of an equilateral triangle of edge
//! `ℓ = sqrt(4 A / (√3 F0))`, A the area of M. Where M is a tube whose circumference c is
//! shorter than ℓ (a leg, a tail, a spike), a patch that size is longer than the tube is
//! around: the patches there are strips, and the triangles in them slivers. (Triangles of
//! area A_p laid around a tube in rings of three are at best isosceles with an apex of
//! `2 atan(c² / (36 A_p))`: 7.3° when c = ℓ.) Measured on the level-5 results of
//! `../shared/meshes`: the patches whose triangles are stretched 5 to 11 times (ratio of the
//! singular values of the map from the reference grid) are such strips, and the stretch is
//! as large in their middle as at their corners, where no relaxation inside a patch can
//! reach it: a uniformly stretched grid is a fixed point of every local target.
//!
//! This module measures how much of M is such a tube for a given F0:
//! - the *shape diameter* d of each face of M: the median length of 7 rays cast inward from
//!   its centroid (along the inward normal and 6 more around it, 26.6° off) to the first
//!   face where they leave M (on a sphere of radius r it is 1.79 r; across a flat plate its
//!   thickness times 1.12);
//! - a face is *thin* for F0 when `π d < ℓ` and M curves around that thickness there
//!   (`κ d ≥ 0.5`, κ the largest principal curvature of the face's shape operator, the
//!   linear map that takes its edges to the changes of the vertex normals along them). The
//!   curvature test tells a tube from a flat plate (fandisk's walls), where a patch can lie
//!   on one side.

use crate::kernels::bvh::{MeshBvh, for_each_leaf_on_ray};
use crate::kernels::sphere_eval::intersect_triangle;
use crate::mesh::TriMesh;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

/// Share of M's area below which thin parts get no note (`ThinReport::hint`).
pub const THIN_SHARE_NOTE: f64 = 0.05;

/// Share of M's area that the hint's base size (`ThinReport::faces_for_1pct`) takes it under.
pub const THIN_SHARE_TARGET: f64 = 0.01;

/// The largest base the goals allow by default (150 faces); the note gives the share there.
pub const LARGE_BASE_FACES: usize = 150;

/// The largest base size `ThinParts::faces_for_share` looks at.
pub const MAX_HINT_FACES: usize = 1 << 14;

/// Per-face thickness measures of M (see the module docs).
#[derive(Clone, Debug)]
pub struct ThinParts {
    /// Area of each face of M.
    pub area: Vec<f64>,
    /// Shape diameter of each face (infinite where no ray found the far side).
    pub diameter: Vec<f64>,
    /// Whether M curves around its thickness at the face (`κ d ≥ 0.5`).
    pub wraps: Vec<bool>,
    total: f64,
}

/// What the report says of the thin parts for the chosen base.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ThinReport {
    /// Share of M's area on tubes thinner than a base edge, for the base's face count.
    pub area_share: f64,
    /// The same for a base of [`LARGE_BASE_FACES`] faces.
    pub area_share_150: f64,
    /// The smallest base face count (even) at which the share is under 1%, if one up to
    /// `MAX_HINT_FACES` is.
    pub faces_for_1pct: Option<usize>,
}

/// Edge of an equilateral triangle of mean patch area, for a base of `faces` faces.
pub fn base_edge(total_area: f64, faces: usize) -> f64 {
    (4.0 * total_area / (3f64.sqrt() * faces.max(1) as f64)).sqrt()
}

impl ThinParts {
    /// Measure M (closed, oriented outward) through `bvh`, a BVH of the same faces.
    pub fn measure(mesh: &TriMesh, bvh: &MeshBvh) -> Self {
        let area = mesh.face_areas();
        let total = area.iter().sum();
        let normals = mesh.vertex_normals();
        let diameter = (0..mesh.faces.len())
            .into_par_iter()
            .map(|f| shape_diameter(mesh, bvh, f))
            .collect::<Vec<_>>();
        let wraps = (0..mesh.faces.len())
            .into_par_iter()
            .map(|f| {
                let d = diameter[f];
                d.is_finite() && largest_curvature(mesh, &normals, f) * d >= 0.5
            })
            .collect();
        Self {
            area,
            diameter,
            wraps,
            total,
        }
    }

    /// Share of M's area on tubes thinner than the edge of a base patch, for `faces` base
    /// faces.
    pub fn share(&self, faces: usize) -> f64 {
        if self.total <= 0.0 {
            return 0.0;
        }
        let edge = base_edge(self.total, faces);
        let thin: f64 = (0..self.area.len())
            .filter(|&f| self.wraps[f] && std::f64::consts::PI * self.diameter[f] < edge)
            .map(|f| self.area[f])
            .fold(0.0, |a, b| a + b);
        thin / self.total
    }

    /// The smallest even base face count (≥ 20, ≤ [`MAX_HINT_FACES`]) whose share is under
    /// `target`; the share only falls as the count grows, so this is a bisection.
    pub fn faces_for_share(&self, target: f64) -> Option<usize> {
        if self.share(MAX_HINT_FACES) >= target {
            return None;
        }
        let (mut lo, mut hi) = (10usize, MAX_HINT_FACES / 2); // in units of 2 faces
        if self.share(2 * lo) < target {
            return Some(2 * lo);
        }
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.share(2 * mid) < target {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Some(2 * hi)
    }

    /// The report's figures for a base of `faces` faces.
    pub fn report(&self, faces: usize) -> ThinReport {
        ThinReport {
            area_share: self.share(faces),
            area_share_150: self.share(LARGE_BASE_FACES),
            faces_for_1pct: self.faces_for_share(THIN_SHARE_TARGET),
        }
    }
}

impl ThinReport {
    /// A note for stderr when the share is at least [`THIN_SHARE_NOTE`], for a base of
    /// `faces` faces.
    pub fn hint(&self, faces: usize) -> Option<String> {
        if self.area_share < THIN_SHARE_NOTE {
            return None;
        }
        let mut more = String::new();
        if faces < LARGE_BASE_FACES {
            more += &format!(
                "with --base-faces {LARGE_BASE_FACES} it is {:.1}%; ",
                100.0 * self.area_share_150
            );
        }
        more += &match self.faces_for_1pct {
            Some(n) => format!("it falls under 1% at {n} faces"),
            None => format!("no base of up to {MAX_HINT_FACES} faces takes it under 1%"),
        };
        Some(format!(
            "{:.1}% of the input's area is on parts thinner than a base patch (legs, tails, spikes: their circumference is under the patch edge), where the patches are strips along the part or wrap around it, and their triangles are stretched; a larger base shortens them: {more}",
            100.0 * self.area_share
        ))
    }
}

/// The largest principal curvature (in magnitude) on face `f`: the symmetric part of the
/// linear map S, in the face's plane, with `S e = Δn` for its two edges from the first corner
/// and the changes of the vertex normals along them.
fn largest_curvature(mesh: &TriMesh, normals: &[DVec3], f: usize) -> f64 {
    let [a, b, c] = mesh.faces[f].map(|i| i as usize);
    let n = mesh.face_normal_scaled(f).normalize_or_zero();
    if n == DVec3::ZERO {
        return 0.0;
    }
    let (u, w) = n.any_orthonormal_pair();
    let (e1, e2) = (
        mesh.positions[b] - mesh.positions[a],
        mesh.positions[c] - mesh.positions[a],
    );
    let (d1, d2) = (normals[b] - normals[a], normals[c] - normals[a]);
    // S [e1 e2] = [d1 d2] in (u, w) coordinates.
    let e = glam::DMat2::from_cols(
        glam::DVec2::new(e1.dot(u), e1.dot(w)),
        glam::DVec2::new(e2.dot(u), e2.dot(w)),
    );
    if e.determinant().abs() <= f64::MIN_POSITIVE {
        return 0.0;
    }
    let dn = glam::DMat2::from_cols(
        glam::DVec2::new(d1.dot(u), d1.dot(w)),
        glam::DVec2::new(d2.dot(u), d2.dot(w)),
    );
    let s = dn * e.inverse();
    // Eigenvalues of the symmetric part [[p, q], [q, r]].
    let (p, q, r) = (s.x_axis.x, 0.5 * (s.y_axis.x + s.x_axis.y), s.y_axis.y);
    let mean = 0.5 * (p + r);
    let radius = (0.25 * (p - r) * (p - r) + q * q).sqrt();
    mean.abs() + radius
}

/// The shape diameter of face `f` (see the module docs).
fn shape_diameter(mesh: &TriMesh, bvh: &MeshBvh, f: usize) -> f64 {
    let [a, b, c] = mesh.corners(f);
    let n = mesh.face_normal_scaled(f).normalize_or_zero();
    if n == DVec3::ZERO {
        return f64::INFINITY;
    }
    let o = (a + b + c) / 3.0;
    let (t1, t2) = n.any_orthonormal_pair();
    let tilt = 0.5f64; // tan 26.6°
    let origin = o.as_vec3();
    let mut lengths = Vec::with_capacity(7);
    for k in 0..7 {
        let dir = if k == 0 {
            -n
        } else {
            let th = k as f64 * std::f64::consts::TAU / 6.0;
            (-n + (t1 * th.cos() + t2 * th.sin()) * tilt).normalize()
        };
        let d = dir.as_vec3();
        let mut best = f32::INFINITY;
        for_each_leaf_on_ray(bvh, origin, d, 0.0, f32::INFINITY, |g| {
            if g as usize == f {
                return best;
            }
            let [p, q, r] = bvh.triangle(g);
            let (t, u, v, det) = intersect_triangle(origin, d, p, q, r);
            // det < 0: the face's normal points along the ray (where it leaves M).
            if det < 0.0 && u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0 && t < best {
                best = t;
            }
            best
        });
        if best.is_finite() {
            lengths.push(best as f64);
        }
    }
    if lengths.is_empty() {
        return f64::INFINITY;
    }
    lengths.sort_by(f64::total_cmp);
    lengths[lengths.len() / 2]
}
