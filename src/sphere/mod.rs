//! Sphere parameterization (Sect. 6): a bijective map M -> M' onto the unit sphere.
//!
//! Method (Praun & Hoppe 2003 style progressive embedding):
//! 1. [`simplify`]: half-edge collapses (shortest edge first, link condition, no normal flips
//!    on M) reduce M to a tetrahedron; the collapse sequence is recorded.
//! 2. [`embed`]: the tetrahedron is placed on the sphere and the vertex splits are replayed in
//!    reverse. Each new vertex is placed inside the kernel of its ring (a point close to the
//!    vertex it splits from, inside the sector it takes over, is always valid), so no face is
//!    ever inverted. Every move afterwards is accepted only when all faces of the moved vertex
//!    stay positively oriented. Moves lower a near-conformal energy of the map sphere -> M
//!    (a concave power of the area-weighted MIPS energy, so that most faces keep their shape
//!    and the distortion forced by protrusions stays on few faces, plus a barrier that keeps
//!    the area ratio of compressed faces above about 1e-3); global flip-free sweeps (colour
//!    classes in parallel) run each time the vertex count grows by 1.5x.
//! 3. The result is checked: zero flips, spherical areas summing to 4 pi, unit points.
mod embed;
mod simplify;

use crate::{Error, Result, TriMesh};
use glam::DVec3;

/// Area distortion of the sphere map.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Distortion {
    /// Ratio (sphere area share / surface area share) per face: quantiles.
    pub area_ratio_min: f64,
    pub area_ratio_p1: f64,
    pub area_ratio_median: f64,
    pub area_ratio_p99: f64,
    pub area_ratio_max: f64,
    /// Anisotropy sigma1 / sigma2 (1 when conformal) of the affine map from each face of M to
    /// its chord triangle on the sphere: quantiles over the faces.
    pub anisotropy_median: f64,
    pub anisotropy_p90: f64,
    pub anisotropy_p99: f64,
    pub anisotropy_max: f64,
}

/// M' : the vertices of M mapped onto the unit sphere, same connectivity.
pub struct SphereMap {
    pub points: Vec<DVec3>,
    pub flips: usize,
    pub distortion: Distortion,
}

/// Map the closed genus-0 mesh onto the unit sphere without flipped faces.
pub fn parameterize(mesh: &TriMesh) -> Result<SphereMap> {
    let n = mesh.positions.len();
    if n < 4 || mesh.faces.len() != 2 * n - 4 {
        return Err(Error::Parameterization(format!(
            "expected a closed genus-0 mesh (F = 2V - 4), got {} vertices and {} faces",
            n,
            mesh.faces.len()
        )));
    }
    let trace = std::env::var_os("SHRINKWRAP_SPHERE_TRACE").is_some();
    let t0 = std::time::Instant::now();
    let h = simplify::simplify(&mesh.positions, &mesh.faces).map_err(Error::Parameterization)?;
    let t1 = std::time::Instant::now();
    let points = embed::embed(&mesh.positions, &mesh.faces, &h, params_from_env())
        .map_err(Error::Parameterization)?;
    if trace {
        eprintln!(
            "sphere: simplify {:.3} s ({} collapses), embed {:.3} s",
            (t1 - t0).as_secs_f64(),
            h.collapses.len(),
            t1.elapsed().as_secs_f64()
        );
    }
    let flips = count_flips(&points, &mesh.faces);
    if flips != 0 {
        return Err(Error::Parameterization(format!(
            "{flips} of {} faces are flipped on the sphere",
            mesh.faces.len()
        )));
    }
    if let Some(v) = points
        .iter()
        .position(|p| !p.is_finite() || (p.length() - 1.0).abs() > 1e-9)
    {
        return Err(Error::Parameterization(format!(
            "sphere point of vertex {v} is not a unit vector ({:?})",
            points[v]
        )));
    }
    let areas = spherical_areas(&points, &mesh.faces);
    let total: f64 = areas.iter().sum();
    let four_pi = 4.0 * std::f64::consts::PI;
    if (total - four_pi).abs() > 1e-6 * four_pi {
        return Err(Error::Parameterization(format!(
            "the spherical triangles cover an area of {total} instead of 4 pi = {four_pi}: the map is not one-to-one"
        )));
    }
    let distortion = distortion(mesh, &points, &areas);
    Ok(SphereMap {
        points,
        flips,
        distortion,
    })
}

/// Tuning hook for experiments:
/// `SHRINKWRAP_SPHERE_PARAMS=level_sweeps,growth,final_sweeps,insert_iters[,lambda[,pow[,eps]]]`
/// (default 20,1.5,8,4,6e-6,0.375,0.1; lambda < 0 selects the former L2 stretch energy).
/// `SHRINKWRAP_SPHERE_TRACE=1` prints the stage timings.
fn params_from_env() -> embed::Params {
    let mut p = embed::Params::default();
    if let Ok(s) = std::env::var("SHRINKWRAP_SPHERE_PARAMS") {
        let v: Vec<f64> = s.split(',').filter_map(|x| x.parse().ok()).collect();
        if v.len() >= 4 {
            p = embed::Params {
                level_sweeps: v[0] as usize,
                growth: v[1],
                final_sweeps: v[2] as usize,
                insert_iters: v[3] as usize,
                lambda: v.get(4).copied().unwrap_or(p.lambda),
                pow: v.get(5).copied().unwrap_or(p.pow),
                eps: v.get(6).copied().unwrap_or(p.eps),
            };
        }
    }
    p
}

/// Signed area (solid angle) of each spherical triangle (Van Oosterom & Strackee).
pub fn spherical_areas(points: &[DVec3], faces: &[[u32; 3]]) -> Vec<f64> {
    faces
        .iter()
        .map(|&[a, b, c]| {
            let (a, b, c) = (points[a as usize], points[b as usize], points[c as usize]);
            let num = a.dot(b.cross(c));
            let den = 1.0 + a.dot(b) + b.dot(c) + c.dot(a);
            2.0 * num.atan2(den)
        })
        .collect()
}

/// sigma1 / sigma2 of the affine map from the triangle p to the triangle q (in 3D):
/// kappa = (s1/s2 + s2/s1) / 2 = sum_i cot(angle_i of p) |edge_i of q|^2 / (4 area of q).
pub fn anisotropy(p: [DVec3; 3], q: [DVec3; 3]) -> f64 {
    let aq2 = (q[1] - q[0]).cross(q[2] - q[0]).length();
    let mut k = 0.0;
    for i in 0..3 {
        let (j, l) = ((i + 1) % 3, (i + 2) % 3);
        let (u, v) = (p[j] - p[i], p[l] - p[i]);
        let cot = u.dot(v) / u.cross(v).length();
        k += cot * q[j].distance_squared(q[l]);
    }
    let k = (k / (2.0 * aq2)).max(1.0);
    if k.is_finite() {
        k + (k * k - 1.0).sqrt()
    } else {
        f64::INFINITY
    }
}

fn distortion(mesh: &TriMesh, points: &[DVec3], sph: &[f64]) -> Distortion {
    let surf: Vec<f64> = (0..mesh.faces.len()).map(|f| mesh.face_area(f)).collect();
    let ts: f64 = surf.iter().sum();
    let tp: f64 = sph.iter().sum();
    let mut r: Vec<f64> = surf
        .iter()
        .zip(sph)
        .map(|(&s, &p)| (p / tp) / (s / ts).max(f64::MIN_POSITIVE))
        .collect();
    r.sort_by(|a, b| a.total_cmp(b));
    let mut an: Vec<f64> = mesh
        .faces
        .iter()
        .map(|&[a, b, c]| {
            let ix = [a as usize, b as usize, c as usize];
            anisotropy(ix.map(|i| mesh.positions[i]), ix.map(|i| points[i]))
        })
        .collect();
    an.sort_by(|a, b| a.total_cmp(b));
    let qa = |t: f64| an[((an.len() - 1) as f64 * t).round() as usize];
    let q = |t: f64| r[((r.len() - 1) as f64 * t).round() as usize];
    Distortion {
        anisotropy_median: qa(0.5),
        anisotropy_p90: qa(0.9),
        anisotropy_p99: qa(0.99),
        anisotropy_max: an[an.len() - 1],
        area_ratio_min: r[0],
        area_ratio_p1: q(0.01),
        area_ratio_median: q(0.5),
        area_ratio_p99: q(0.99),
        area_ratio_max: r[r.len() - 1],
    }
}

/// Faces of the sphere mesh whose orientation about the centre is reversed or degenerate.
pub fn count_flips(points: &[DVec3], faces: &[[u32; 3]]) -> usize {
    faces
        .iter()
        .filter(|&&[a, b, c]| {
            let (a, b, c) = (points[a as usize], points[b as usize], points[c as usize]);
            (b - a).cross(c - a).dot(a + b + c) <= 0.0
        })
        .count()
}
