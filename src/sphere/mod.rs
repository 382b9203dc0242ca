//! Sphere parameterization (Sect. 6): a bijective map M -> M' onto the unit sphere.
//!
//! Method (Praun & Hoppe 2003 style progressive embedding):
//! 1. `simplify`: half-edge collapses (shortest edge first, link condition, no normal flips
//!    on M) reduce M to a tetrahedron; the collapse sequence is recorded.
//! 2. `embed`: the tetrahedron is placed on the sphere and the vertex splits are replayed in
//!    reverse. Each new vertex is placed inside the kernel of its ring (a point close to the
//!    vertex it splits from, inside the sector it takes over, is always valid), so no face is
//!    ever inverted. Every move afterwards is accepted only when all faces of the moved vertex
//!    stay positively oriented. Moves lower the L2 stretch (Sander et al. 2001) of the map
//!    sphere -> M, which keeps spherical areas roughly proportional to surface areas; global
//!    flip-free sweeps (colour classes in parallel) run each time the vertex count grows by 1.5x.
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
    let distortion = distortion(mesh, &areas);
    Ok(SphereMap {
        points,
        flips,
        distortion,
    })
}

/// Tuning hook for experiments: `SHRINKWRAP_SPHERE_PARAMS=level_sweeps,growth,final_sweeps,insert_iters`
/// (default 20,1.5,8,4); `SHRINKWRAP_SPHERE_DIRICHLET=κ` sets the inverse-stretch weight
/// (default 1). `SHRINKWRAP_SPHERE_TRACE=1` prints the stage timings.
fn params_from_env() -> embed::Params {
    let mut p = embed::Params::default();
    if let Ok(s) = std::env::var("SHRINKWRAP_SPHERE_PARAMS") {
        let v: Vec<f64> = s.split(',').filter_map(|x| x.parse().ok()).collect();
        if v.len() == 4 {
            p = embed::Params {
                level_sweeps: v[0] as usize,
                growth: v[1],
                final_sweeps: v[2] as usize,
                insert_iters: v[3] as usize,
                ..p
            };
        }
    }
    if let Some(k) = std::env::var("SHRINKWRAP_SPHERE_DIRICHLET")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        p.inverse_stretch = k;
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

fn distortion(mesh: &TriMesh, sph: &[f64]) -> Distortion {
    let surf = mesh.face_areas();
    let ts: f64 = surf.iter().sum();
    let tp: f64 = sph.iter().sum();
    let mut r: Vec<f64> = surf
        .iter()
        .zip(sph)
        .map(|(&s, &p)| (p / tp) / (s / ts).max(f64::MIN_POSITIVE))
        .collect();
    r.sort_by(|a, b| a.total_cmp(b));
    let q = |t: f64| r[((r.len() - 1) as f64 * t).round() as usize];
    Distortion {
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
