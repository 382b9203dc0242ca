//! Sphere parameterization (Sect. 6). (Stub: being written.)
use crate::{Result, TriMesh};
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

pub fn parameterize(_mesh: &TriMesh) -> Result<SphereMap> {
    unimplemented!()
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
