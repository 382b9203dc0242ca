//! Kernel `relax`: density-weighted umbrella relaxation, paper eq. (1):
//! `p ← (1−α) p + α Σ d_j q_j / Σ d_j` over the 1-ring q_j of p, where d_j is the average
//! length, measured on M, of the edges at q_j (kernel `density`).
//!
//! Jacobi style: every invocation reads the old positions and writes a new buffer (ping-pong).
//! Two variants, chosen by `RelaxParams::mode`; each reads the positions on M (`surface`)
//! and the sphere pre-images (`sphere`):
//! - [`MODE_SPHERE`] (Sect. 7): the umbrella of the pre-images, re-projected onto the unit
//!   sphere (the pipeline then evaluates F). Writes pre-images.
//! - [`MODE_SURFACE`] (Sect. 4): the umbrella step on M, made tangential (its component along
//!   the vertex normal is removed); the projection kernel then puts it back onto M. Writes
//!   positions. Departure from the paper: the paper moves along the full umbrella vector and
//!   relies on P alone; removing the normal part keeps the membrane from shrinking.

use super::{Vec4, v3, v4};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use rayon::prelude::*;

pub const MODE_SPHERE: u32 = 0;
pub const MODE_SURFACE: u32 = 1;

/// Uniforms of `relax`. Mirrors WGSL `struct RelaxParams` (16 bytes).
///
/// Buffers, in binding order: `ring_offsets`, `ring` (CSR 1-rings), `fan` (for each ring slot
/// of a vertex, the opposite edge (a, b) of one incident face, counter-clockwise; a closed mesh
/// has as many incident faces as neighbours), `surface`, `sphere`, `density`, `normals`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RelaxParams {
    pub vertex_count: u32,
    pub mode: u32,
    pub alpha: f32,
    /// [`MODE_SURFACE`] only: weight of the shape term (0 = plain umbrella, 1 = only the
    /// equilateral targets).
    pub shape: f32,
}

/// One invocation of `relax`: the new position (or pre-image) of vertex `id`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn relax_invocation(
    id: usize,
    params: &RelaxParams,
    ring_offsets: &[u32],
    ring: &[u32],
    fan: &[[u32; 2]],
    surface: &[Vec4],
    sphere: &[Vec4],
    density: &[f32],
    normals: &[Vec4],
) -> Vec4 {
    let (lo, hi) = (ring_offsets[id], ring_offsets[id + 1]);
    let mut wsum = 0.0f32;
    for k in lo..hi {
        wsum += density[ring[k as usize] as usize];
    }
    let p = v3(surface[id]);
    let s = v3(sphere[id]);
    if wsum <= 0.0 {
        return if params.mode == MODE_SURFACE {
            surface[id]
        } else {
            sphere[id]
        };
    }
    if params.mode == MODE_SURFACE {
        let mut centre = Vec3::ZERO;
        for k in lo..hi {
            let j = ring[k as usize] as usize;
            centre += v3(surface[j]) * density[j];
        }
        let n = v3(normals[id]);
        // Shape term: the mean of the apexes that would make each incident face equilateral
        // (in the tangent plane). The umbrella alone is affine invariant and cannot undo a
        // stretch inherited from the sphere map; this term can.
        let mut apex = Vec3::ZERO;
        for k in lo..hi {
            let [a, b] = fan[k as usize];
            let (pa, pb) = (v3(surface[a as usize]), v3(surface[b as usize]));
            let e = pb - pa;
            let towards = n.cross(e).normalize_or_zero();
            apex += (pa + pb) * 0.5 + towards * (0.866_025_4 * e.length());
        }
        let count = (hi - lo) as f32;
        let target = (centre / wsum) * (1.0 - params.shape) + (apex / count) * params.shape;
        let mut step = (target - p) * params.alpha;
        step -= n * n.dot(step);
        return v4(p + step);
    }
    let mut centre_sphere = Vec3::ZERO;
    for k in lo..hi {
        let j = ring[k as usize] as usize;
        centre_sphere += v3(sphere[j]) * density[j];
    }
    let step = (centre_sphere / wsum - s) * params.alpha;
    let moved = s + step;
    let len = moved.length();
    if len > 0.0 {
        v4(moved / len)
    } else {
        sphere[id]
    }
}

/// CPU reference of the `relax` dispatch (one Jacobi step; reads the old buffers, writes `out`).
#[allow(clippy::too_many_arguments)]
pub fn relax(
    params: &RelaxParams,
    ring_offsets: &[u32],
    ring: &[u32],
    fan: &[[u32; 2]],
    surface: &[Vec4],
    sphere: &[Vec4],
    density: &[f32],
    normals: &[Vec4],
    out: &mut Vec<Vec4>,
) {
    (0..params.vertex_count as usize)
        .into_par_iter()
        .map(|id| {
            relax_invocation(
                id,
                params,
                ring_offsets,
                ring,
                fan,
                surface,
                sphere,
                density,
                normals,
            )
        })
        .collect_into_vec(out);
}

/// One invocation of `density`: the average length, on M, of the edges at vertex `id`.
#[inline]
pub fn density_invocation(id: usize, ring_offsets: &[u32], ring: &[u32], surface: &[Vec4]) -> f32 {
    let p = v3(surface[id]);
    let (lo, hi) = (ring_offsets[id], ring_offsets[id + 1]);
    let mut sum = 0.0f32;
    for k in lo..hi {
        sum += (v3(surface[ring[k as usize] as usize]) - p).length();
    }
    if hi > lo { sum / (hi - lo) as f32 } else { 0.0 }
}

/// CPU reference of the `density` dispatch.
pub fn density(ring_offsets: &[u32], ring: &[u32], surface: &[Vec4], out: &mut Vec<f32>) {
    (0..ring_offsets.len() - 1)
        .into_par_iter()
        .map(|id| density_invocation(id, ring_offsets, ring, surface))
        .collect_into_vec(out);
}
