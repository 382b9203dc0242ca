//! Two-sided surface distances between a reference mesh and a candidate mesh.
//!
//! Follows `shared/tools/quality.py` (which uses trimesh):
//! - each surface is sampled with `n` area-proportional points (the same `n` for both sides;
//!   by default `max(50_000, 4·max(F_ref, F_cand))`) and, in addition, all of its referenced
//!   vertices, face centroids and edge midpoints;
//! - every sample's exact distance to the other surface is taken ([`ClosestPoint`]);
//! - one-sided Hausdorff = max over samples *and* vertices (and, unlike quality.py, also the
//!   face centroids and edge midpoints, where a coarse surface tends to be farthest from a curved one, so the
//!   estimate is at least as large and depends less on the random samples); one-sided RMS = sqrt(mean d²) over
//!   the area samples only (vertices are not area-uniform, so they are left out of the mean);
//! - two-sided Hausdorff = max of the two one-sided values; two-sided RMS = sqrt of the mean of
//!   d² over the area samples of both sides together (= sqrt((rms₁² + rms₂²) / 2), as both sides
//!   have `n` samples);
//! - everything is divided by the reference mesh's bounding-box diagonal.
//!
//! Sampling departs from quality.py in one way: instead of i.i.d. area-uniform points it is
//! stratified (sample `i` sits at cumulative area `(i + u_i) / n · A`, then uniformly inside that
//! face), from a counter-based generator with a fixed seed. It is still area-proportional, has
//! lower variance, is deterministic under any thread count, and consecutive samples lie on
//! the same or neighbouring faces, so the previous answer makes a good starting guess for the
//! next query.

use super::closest::ClosestPoint;
use crate::mesh::TriMesh;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

/// Two-sided distances, all relative to `diagonal` (the reference's bounding-box diagonal).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Distances {
    /// max(hausdorff_ref_to_cand, hausdorff_cand_to_ref).
    pub hausdorff: f64,
    /// sqrt(mean d²) over the area samples of both sides.
    pub rms: f64,
    /// Largest distance from a reference sample or vertex to the candidate surface.
    pub hausdorff_ref_to_cand: f64,
    /// Largest distance from a candidate sample or vertex to the reference surface.
    pub hausdorff_cand_to_ref: f64,
    /// RMS distance of the reference's area samples to the candidate surface.
    pub rms_ref_to_cand: f64,
    /// RMS distance of the candidate's area samples to the reference surface.
    pub rms_cand_to_ref: f64,
    /// The reference's bounding-box diagonal (absolute units) that the values are divided by.
    pub diagonal: f64,
}

/// Options of [`surface_distances_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DistanceOptions {
    /// Area samples per side (vertices come on top). `0` (the default) picks
    /// `max(50_000, 4 · max(F_ref, F_cand))`.
    pub samples_per_side: usize,
    /// Seed of the sampling; the reference uses `seed`, the candidate `seed + 1`. Default 0.
    pub seed: u64,
}

/// Samples per rayon task; consecutive samples in a block reuse the previous hit as a hint.
const BLOCK: usize = 2048;

#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[inline]
fn unit_f64(x: u64) -> f64 {
    (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Area-proportional sampler of one mesh (stratified, counter-based).
struct Sampler<'a> {
    mesh: &'a TriMesh,
    /// Inclusive cumulative face areas.
    cum: Vec<f64>,
    n: usize,
    seed: u64,
}

impl<'a> Sampler<'a> {
    fn new(mesh: &'a TriMesh, n: usize, seed: u64) -> Self {
        let mut acc = 0.0;
        let cum = (0..mesh.faces.len())
            .map(|f| {
                acc += mesh.face_area(f);
                acc
            })
            .collect::<Vec<_>>();
        let total = cum.last().copied().unwrap_or(0.0);
        // A surface without area has nothing to sample; only its vertices count then.
        let n = if total > 0.0 { n } else { 0 };
        Self { mesh, cum, n, seed }
    }

    /// Sample `i` (0 ≤ i < n): its face and position.
    #[inline]
    fn sample(&self, i: usize) -> (u32, DVec3) {
        let base = splitmix64(self.seed.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ i as u64);
        let r0 = unit_f64(base);
        let r1 = unit_f64(splitmix64(base ^ 0x1));
        let r2 = unit_f64(splitmix64(base ^ 0x2));
        let total = *self.cum.last().unwrap();
        let t = (i as f64 + r0) / self.n as f64 * total;
        let f = self
            .cum
            .partition_point(|&c| c <= t)
            .min(self.cum.len() - 1);
        let [a, b, c] = self.mesh.corners(f);
        let s = r1.sqrt();
        let p = a * (1.0 - s) + b * (s * (1.0 - r2)) + c * (s * r2);
        (f as u32, p)
    }
}

/// `n` area-proportional sample points on `mesh` (stratified; see the module docs), with the
/// face each lies on.
pub fn sample_surface(mesh: &TriMesh, n: usize, seed: u64) -> Vec<(u32, DVec3)> {
    let s = Sampler::new(mesh, n, seed);
    (0..s.n).into_par_iter().map(|i| s.sample(i)).collect()
}

/// Max distance and sum of squared distances of some points to `target`.
#[derive(Clone, Copy, Default)]
struct Acc {
    max: f64,
    sum2: f64,
}

impl Acc {
    fn merge(a: Acc, b: Acc) -> Acc {
        Acc {
            max: a.max.max(b.max),
            sum2: a.sum2 + b.sum2,
        }
    }
}

/// Distances of `count` points, produced by `point(i)`, to `target`, in parallel blocks.
fn distances_of(count: usize, target: &ClosestPoint, point: impl Fn(usize) -> DVec3 + Sync) -> Acc {
    let blocks = count.div_ceil(BLOCK);
    (0..blocks)
        .into_par_iter()
        .map(|b| {
            let mut acc = Acc::default();
            let mut hint = None;
            for i in b * BLOCK..((b + 1) * BLOCK).min(count) {
                let h = target.query_with_hint(point(i), hint);
                hint = Some(h.face);
                acc.max = acc.max.max(h.dist);
                acc.sum2 += h.dist * h.dist;
            }
            acc
        })
        .reduce(Acc::default, Acc::merge)
}

/// One side: (Hausdorff over samples and vertices, RMS over samples), absolute units.
fn one_sided(src: &TriMesh, target: &ClosestPoint, n: usize, seed: u64) -> (f64, f64) {
    let sampler = Sampler::new(src, n, seed);
    let samples = distances_of(sampler.n, target, |i| sampler.sample(i).1);
    let mut used = vec![false; src.positions.len()];
    for f in &src.faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let verts: Vec<DVec3> = (0..src.positions.len())
        .filter(|&v| used[v])
        .map(|v| src.positions[v])
        .collect();
    let vertices = distances_of(verts.len(), target, |i| verts[i]);
    // Face centroids and edge midpoints: where a coarse surface tends to be farthest from a
    // curved one. Cheap, and they make the Hausdorff estimate depend less on where the random
    // samples fall. Each edge is taken once, from the face where it runs from the lower to the
    // higher vertex index (every edge of a closed, consistently oriented mesh has one).
    let centroids = distances_of(src.faces.len(), target, |f| {
        let [a, b, c] = src.corners(f);
        (a + b + c) / 3.0
    });
    let mids: Vec<DVec3> = src
        .faces
        .iter()
        .flat_map(|f| (0..3).map(move |k| (f[k], f[(k + 1) % 3])))
        .filter(|(a, b)| a < b)
        .map(|(a, b)| 0.5 * (src.positions[a as usize] + src.positions[b as usize]))
        .collect();
    let midpoints = distances_of(mids.len(), target, |i| mids[i]);
    let rms = if sampler.n > 0 {
        (samples.sum2 / sampler.n as f64).sqrt()
    } else {
        0.0
    };
    (
        samples
            .max
            .max(vertices.max)
            .max(centroids.max)
            .max(midpoints.max),
        rms,
    )
}

/// Two-sided distances between `reference` and `candidate` with default options.
/// Panics if either mesh has no faces.
pub fn surface_distances(reference: &TriMesh, candidate: &TriMesh) -> Distances {
    surface_distances_with(reference, candidate, &DistanceOptions::default())
}

/// Two-sided distances between `reference` and `candidate` (see the module docs).
/// Panics if either mesh has no faces.
pub fn surface_distances_with(
    reference: &TriMesh,
    candidate: &TriMesh,
    opts: &DistanceOptions,
) -> Distances {
    assert!(
        !reference.faces.is_empty() && !candidate.faces.is_empty(),
        "surface_distances: both meshes need at least one face (reference has {}, candidate {})",
        reference.faces.len(),
        candidate.faces.len()
    );
    let n = if opts.samples_per_side > 0 {
        opts.samples_per_side
    } else {
        50_000.max(4 * reference.faces.len().max(candidate.faces.len()))
    };
    let (cp_ref, cp_cand) = rayon::join(
        || ClosestPoint::new(reference),
        || ClosestPoint::new(candidate),
    );
    let (h_rc, rms_rc) = one_sided(reference, &cp_cand, n, opts.seed);
    let (h_cr, rms_cr) = one_sided(candidate, &cp_ref, n, opts.seed.wrapping_add(1));
    let diag = reference.diagonal();
    Distances {
        hausdorff: h_rc.max(h_cr) / diag,
        rms: ((rms_rc * rms_rc + rms_cr * rms_cr) / 2.0).sqrt() / diag,
        hausdorff_ref_to_cand: h_rc / diag,
        hausdorff_cand_to_ref: h_cr / diag,
        rms_ref_to_cand: rms_rc / diag,
        rms_cand_to_ref: rms_cr / diag,
        diagonal: diag,
    }
}

/// A quick two-sided Hausdorff estimate for comparing candidates (relative to the reference's
/// diagonal): the reference's vertices against the candidate, and the candidate's vertices,
/// face centroids and edge midpoints against the reference (`reference_cp`, built once by
/// the caller). No random samples, so cheaper than [`surface_distances`] when the reference
/// is large; never above it by construction of the point sets, and close to it when the
/// reference is much finer than the candidate.
pub fn vertex_hausdorff(
    reference: &TriMesh,
    reference_cp: &ClosestPoint,
    candidate: &TriMesh,
) -> f64 {
    let cp_cand = ClosestPoint::new(candidate);
    let to_cand = reference
        .positions
        .par_iter()
        .map(|&p| cp_cand.query(p).dist)
        .reduce(|| 0.0, f64::max);
    let pts: Vec<DVec3> = candidate
        .positions
        .iter()
        .copied()
        .chain((0..candidate.faces.len()).map(|f| {
            let [a, b, c] = candidate.corners(f);
            (a + b + c) / 3.0
        }))
        .chain(candidate.faces.iter().flat_map(|f| {
            (0..3).map(move |k| {
                0.5 * (candidate.positions[f[k] as usize]
                    + candidate.positions[f[(k + 1) % 3] as usize])
            })
        }))
        .collect();
    let to_ref = pts
        .par_iter()
        .map(|&p| reference_cp.query(p).dist)
        .reduce(|| 0.0, f64::max);
    to_cand.max(to_ref) / reference.diagonal()
}
