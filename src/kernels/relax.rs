//! Kernel `relax`: density-weighted umbrella relaxation, paper eq. (1):
//! `p ← (1−α) p + α Σ d_j q_j / Σ d_j` over the 1-ring q_j of p, where d_j is the average
//! length, measured on M, of the edges at q_j (kernel `density`).
//!
//! Jacobi style: every invocation reads the old positions and writes a new buffer (ping-pong).
//! Two variants, chosen by `RelaxParams::mode`:
//! - [`MODE_SPHERE`] (Sect. 7): positions are sphere pre-images p'; the result is re-projected
//!   onto the unit sphere (the pipeline then evaluates F).
//! - [`MODE_SURFACE`] (Sect. 4): positions lie on M; the move is made tangential (its component
//!   along the vertex normal is removed), and the projection kernel then puts it back onto M.
//!   Departure from the paper: the paper moves along the full umbrella vector and relies on P
//!   alone; removing the normal part keeps the membrane from shrinking into thin parts.

use super::{Vec4, v3, v4};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

pub const MODE_SPHERE: u32 = 0;
pub const MODE_SURFACE: u32 = 1;

/// Uniforms of `relax`. Mirrors WGSL `struct RelaxParams` (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RelaxParams {
    pub vertex_count: u32,
    pub mode: u32,
    pub alpha: f32,
    pub _pad: u32,
}

/// One invocation of `relax`: the new position of vertex `id`.
#[inline]
pub fn relax_invocation(
    id: usize,
    params: &RelaxParams,
    ring_offsets: &[u32],
    ring: &[u32],
    positions: &[Vec4],
    density: &[f32],
    normals: &[Vec4],
) -> Vec4 {
    let p = v3(positions[id]);
    let mut sum = glam::Vec3::ZERO;
    let mut wsum = 0.0f32;
    for k in ring_offsets[id]..ring_offsets[id + 1] {
        let j = ring[k as usize] as usize;
        let d = density[j];
        sum += v3(positions[j]) * d;
        wsum += d;
    }
    if wsum <= 0.0 {
        return positions[id];
    }
    let centre = sum / wsum;
    let mut step = (centre - p) * params.alpha;
    if params.mode == MODE_SURFACE {
        let n = v3(normals[id]);
        step -= n * n.dot(step);
        return v4(p + step);
    }
    let moved = p + step;
    let len = moved.length();
    if len > 0.0 { v4(moved / len) } else { positions[id] }
}

/// CPU reference of the `relax` dispatch (one Jacobi step; reads `positions`, writes `out`).
#[allow(clippy::too_many_arguments)]
pub fn relax(
    params: &RelaxParams,
    ring_offsets: &[u32],
    ring: &[u32],
    positions: &[Vec4],
    density: &[f32],
    normals: &[Vec4],
    out: &mut Vec<Vec4>,
) {
    (0..params.vertex_count as usize)
        .into_par_iter()
        .map(|id| relax_invocation(id, params, ring_offsets, ring, positions, density, normals))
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
