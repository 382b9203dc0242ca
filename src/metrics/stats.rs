//! Shape statistics: triangle angles, folded edges, coefficient of variation.

use crate::mesh::{Topology, TriMesh};
use rayon::prelude::*;
use serde::Serialize;

/// Statistics of the per-triangle minimum interior angle (degrees), as in quality.py's
/// `min_angle_*`, plus the largest interior angle of any triangle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AngleStats {
    /// Smallest angle of the mesh.
    pub min_deg: f64,
    /// 1st percentile of the per-triangle minimum angle (linear interpolation, as numpy).
    pub p1_deg: f64,
    /// Mean of the per-triangle minimum angle.
    pub mean_deg: f64,
    /// Triangles whose minimum angle is below 5°.
    pub below_5deg: usize,
    /// Largest interior angle of the mesh.
    pub max_deg: f64,
}

/// Angle between two vectors in degrees, via atan2 (accurate for tiny angles; a zero-length
/// edge gives 0°, so a collapsed triangle counts as a sliver).
#[inline]
fn angle_deg(x: glam::DVec3, y: glam::DVec3) -> f64 {
    x.cross(y).length().atan2(x.dot(y)).to_degrees()
}

/// The three interior angles of face `f` in degrees.
pub fn face_angles_deg(mesh: &TriMesh, f: usize) -> [f64; 3] {
    let [a, b, c] = mesh.corners(f);
    [
        angle_deg(b - a, c - a),
        angle_deg(c - b, a - b),
        angle_deg(a - c, b - c),
    ]
}

/// A face with an angle under this many degrees is a sliver (`AngleStats::below_5deg`).
pub const SLIVER_DEG: f64 = 5.0;

/// Per-triangle angle statistics. An empty mesh gives NaNs and zero counts.
pub fn angle_stats(mesh: &TriMesh) -> AngleStats {
    let per: Vec<(f64, f64)> = (0..mesh.faces.len())
        .into_par_iter()
        .map(|f| {
            let a = face_angles_deg(mesh, f);
            (a[0].min(a[1]).min(a[2]), a[0].max(a[1]).max(a[2]))
        })
        .collect();
    if per.is_empty() {
        return AngleStats {
            min_deg: f64::NAN,
            p1_deg: f64::NAN,
            mean_deg: f64::NAN,
            below_5deg: 0,
            max_deg: f64::NAN,
        };
    }
    let mut mins: Vec<f64> = per.iter().map(|p| p.0).collect();
    mins.par_sort_unstable_by(|a, b| a.total_cmp(b));
    let n = mins.len();
    // numpy.percentile(..., 1), default "linear" method.
    let pos = 0.01 * (n - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    let p1 = mins[lo] + (mins[hi] - mins[lo]) * (pos - lo as f64);
    AngleStats {
        min_deg: mins[0],
        p1_deg: p1,
        mean_deg: mins.iter().sum::<f64>() / n as f64,
        below_5deg: mins.iter().filter(|&&a| a < SLIVER_DEG).count(),
        max_deg: per.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max),
    }
}

/// Number of interior edges (exactly two incident faces) whose two unit face normals have a
/// dot product below `threshold` (e.g. -0.5: the faces fold back by more than 120°).
/// Edges with one or more than two faces and faces of zero area are ignored.
pub fn folded_edges(mesh: &TriMesh, threshold: f64) -> usize {
    let topo = Topology::new(mesh.positions.len(), &mesh.faces);
    let mut adj = vec![[u32::MAX; 2]; topo.edges.len()];
    let mut count = vec![0u8; topo.edges.len()];
    for (f, fe) in topo.face_edges.iter().enumerate() {
        for &e in fe {
            let e = e as usize;
            if count[e] < 2 {
                adj[e][count[e] as usize] = f as u32;
            }
            count[e] = count[e].saturating_add(1);
        }
    }
    let normals: Vec<glam::DVec3> = (0..mesh.faces.len())
        .into_par_iter()
        .map(|f| mesh.face_normal_scaled(f).normalize_or_zero())
        .collect();
    (0..adj.len())
        .into_par_iter()
        .filter(|&e| {
            count[e] == 2 && {
                let [f0, f1] = adj[e];
                let (n0, n1) = (normals[f0 as usize], normals[f1 as usize]);
                n0 != glam::DVec3::ZERO && n1 != glam::DVec3::ZERO && n0.dot(n1) < threshold
            }
        })
        .count()
}

/// Coefficient of variation: population standard deviation divided by the mean.
/// An empty slice gives 0.
pub fn coefficient_of_variation(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    var.sqrt() / mean
}
