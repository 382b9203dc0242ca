//! The shapes of the base patches on a level of the hierarchy (faces 4^k·i .. 4^k·(i+1) of
//! level k descend from base face i, README "Output conventions").
//!
//! Not part of the paper: a diagnosis of slivers. Every patch carries the same regular grid,
//! so the grid's triangles take the shape of their patch: a patch much longer than it is wide
//! (a strip) can only hold stretched triangles, whatever the relaxation does. A patch's shape
//! is measured by its isoperimetric ratio, perimeter² / area, relative to an equilateral
//! triangle's (12·√3): 1 for an equilateral patch; an isosceles triangle with a 20° apex has
//! 1.55, with a 10° apex 2.62, with a 5° apex 4.81. [`StripReport`] says how many patches are
//! strips and how many of the level's slivers they hold.

use super::stats::{SLIVER_DEG, face_angles_deg};
use crate::mesh::TriMesh;
use rayon::prelude::*;
use serde::Serialize;

/// A patch whose isoperimetric ratio is over this is a strip: the ratio of an isosceles
/// triangle with an 8.5° apex.
pub const STRIP_RATIO: f64 = 3.0;

/// How many base patches of a level are strips, and how many slivers they hold.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StripReport {
    /// Base patches (base faces).
    pub patches: usize,
    /// Patches whose isoperimetric ratio is over [`STRIP_RATIO`].
    pub strips: usize,
    /// Median and largest isoperimetric ratio of the patches.
    pub ratio_median: f64,
    pub ratio_max: f64,
    /// Faces of the level with an angle under 5°.
    pub slivers: usize,
    /// Of those, the ones in strips.
    pub slivers_in_strips: usize,
}

impl StripReport {
    /// One line for the notes when the level has faces with an angle under 5°: how many of
    /// them lie in strips.
    pub fn note(&self) -> Option<String> {
        (self.slivers > 0).then(|| {
            format!(
                "{} of the {} faces with an angle under 5° lie in the {} of {} base patches that are strips (perimeter² / area over {} times an equilateral triangle's; largest {:.1}), where the patch's regular grid is stretched whatever the relaxation does",
                self.slivers_in_strips,
                self.slivers,
                self.strips,
                self.patches,
                STRIP_RATIO,
                self.ratio_max
            )
        })
    }
}

/// Isoperimetric ratio of every base patch of `level` (`base_faces` patches of equal face
/// count): perimeter² / (12·√3 · area), the perimeter summed over the edges whose two faces
/// lie in different patches (on a closed manifold level, each edge has two faces). A patch of
/// zero area gives infinity; a face count that is not a multiple of `base_faces` gives none.
pub fn patch_ratios(level: &TriMesh, base_faces: usize) -> Vec<f64> {
    let per = level.faces.len() / base_faces.max(1);
    if per == 0 || per * base_faces != level.faces.len() {
        return Vec::new();
    }
    // Every face's three edges, keyed by their vertices and sorted, so that the two faces of
    // an edge are neighbours in the list.
    let mut edges: Vec<(u64, u32)> = level
        .faces
        .par_iter()
        .enumerate()
        .flat_map_iter(|(f, t)| {
            (0..3).map(move |k| {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                (
                    (u64::from(a.min(b)) << 32) | u64::from(a.max(b)),
                    (f / per) as u32,
                )
            })
        })
        .collect();
    edges.par_sort_unstable();
    let mut perimeter = vec![0.0f64; base_faces];
    for pair in edges.windows(2) {
        let ((key, p), (next, q)) = (pair[0], pair[1]);
        if key == next && p != q {
            let (a, b) = ((key >> 32) as usize, (key & 0xFFFF_FFFF) as usize);
            let len = level.positions[a].distance(level.positions[b]);
            perimeter[p as usize] += len;
            perimeter[q as usize] += len;
        }
    }
    let equilateral = 12.0 * 3f64.sqrt();
    patch_areas(level, base_faces)
        .iter()
        .zip(&perimeter)
        .map(|(area, p)| p * p / (equilateral * area))
        .collect()
}

/// The area of every base patch of `level` (`base_faces` patches; patch i is faces
/// `per·i .. per·(i+1)`, `per` = faces / `base_faces`).
pub fn patch_areas(level: &TriMesh, base_faces: usize) -> Vec<f64> {
    let per = level.faces.len() / base_faces.max(1);
    (0..base_faces)
        .map(|b| (b * per..(b + 1) * per).map(|f| level.face_area(f)).sum())
        .collect()
}

/// [`StripReport`] of a level over a base of `base_faces` faces.
pub fn strip_report(level: &TriMesh, base_faces: usize) -> StripReport {
    let ratios = patch_ratios(level, base_faces);
    let mut sorted = ratios.clone();
    sorted.sort_unstable_by(f64::total_cmp);
    let per = level.faces.len() / base_faces.max(1);
    let sliver: Vec<bool> = (0..level.faces.len())
        .into_par_iter()
        .map(|f| face_angles_deg(level, f).iter().any(|&a| a < SLIVER_DEG))
        .collect();
    let slivers = sliver.iter().filter(|&&s| s).count();
    let slivers_in_strips = (0..level.faces.len())
        .filter(|&f| sliver[f] && per > 0 && ratios.get(f / per).is_some_and(|&r| r > STRIP_RATIO))
        .count();
    StripReport {
        patches: ratios.len(),
        strips: ratios.iter().filter(|&&r| r > STRIP_RATIO).count(),
        ratio_median: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
        ratio_max: sorted.last().copied().unwrap_or(f64::NAN),
        slivers,
        slivers_in_strips,
    }
}
