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
            apex += (pa + pb) * 0.5;
            apex += towards * (0.866_025_4 * e.length());
        }
        let count = (hi - lo) as f32;
        let mean = centre / wsum;
        let target = mean + (apex / count - mean) * params.shape;
        let step = (target - p) * params.alpha;
        // The normal part removed after the move, in the shader's order.
        return v4((p + step) - n * n.dot(step));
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

// ---- GPU dispatch (shaders/relax.wgsl) -------------------------------------------------------

use crate::gpu::{Array, Dispatch, GpuFailure, GpuKernels, Job};

impl GpuKernels {
    /// Record one `relax` step on the GPU: the buffers in binding order, `surface` and
    /// `sphere` already resident (so a ping-pong loop can pass last step's output). The job
    /// writes `vertex_count` positions (or pre-images) to its output.
    #[allow(clippy::too_many_arguments)]
    pub fn relax_job(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &Array,
        sphere: &Array,
        density: &[f32],
        normals: &[Vec4],
    ) -> Result<Job, GpuFailure> {
        let out = self.output::<Vec4>("relax out", params.vertex_count as usize);
        self.relax_job_into(
            params,
            ring_offsets,
            ring,
            fan,
            surface,
            sphere,
            &self.upload("density", density),
            normals,
            out,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn relax_job_into(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &Array,
        sphere: &Array,
        density: &Array,
        normals: &[Vec4],
        out: Array,
    ) -> Result<Job, GpuFailure> {
        let n = params.vertex_count as usize;
        for (what, a) in [
            ("surface", surface),
            ("sphere", sphere),
            ("density", density),
        ] {
            self.check_whole(what, a.bytes as usize)?;
        }
        let normal_stride = if normals.is_empty() { 0 } else { 16 };
        let plan = self.plan(n, &[4, 16, normal_stride], Some((ring_offsets, &[4, 8])))?;
        let pipeline = &self.pipelines.relax;
        let params_buf = self.uniform("relax params", params);
        let (offsets_a, ring_a, fan_a, normals_a) = (
            self.upload("ring_offsets", ring_offsets),
            self.upload("ring", ring),
            self.upload("fan", fan),
            self.upload("normals", normals),
        );
        let dispatches = plan
            .iter()
            .map(|c| {
                let chunk = self.chunk_uniform(c);
                let (first, count) = (c.first as u64, c.count as u64);
                let slots = (c.slot_end - c.slot_base) as u64;
                let normals_window = if normals.is_empty() {
                    normals_a.whole()
                } else {
                    normals_a.window(first, count)
                };
                let bind_group = self.bind_group(
                    pipeline,
                    &[
                        (0, params_buf.as_entire_binding()),
                        (1, chunk.as_entire_binding()),
                        (2, offsets_a.window(first, count + 1)),
                        (3, ring_a.window(c.slot_base as u64, slots)),
                        (4, fan_a.window(c.slot_base as u64, slots)),
                        (5, surface.whole()),
                        (6, sphere.whole()),
                        (7, density.whole()),
                        (8, normals_window),
                        (9, out.window(first, count)),
                    ],
                );
                Dispatch {
                    pipeline: pipeline.clone(),
                    bind_group,
                    invocations: c.count,
                }
            })
            .collect();
        Ok(Job {
            dispatches,
            output: out,
        })
    }

    /// `steps` Jacobi steps of `relax` on the GPU with ping-pong buffers: each step reads the
    /// positions (MODE_SURFACE) or pre-images (MODE_SPHERE) the step before wrote; density
    /// and normals stay fixed. Same result as calling [`relax`] `steps` times, feeding `out`
    /// back.
    #[allow(clippy::too_many_arguments)]
    pub fn relax_iterate(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &[Vec4],
        sphere: &[Vec4],
        density: &[f32],
        normals: &[Vec4],
        steps: u32,
    ) -> Result<Vec<Vec4>, GpuFailure> {
        let jobs = self.relax_ping_pong(
            params,
            ring_offsets,
            ring,
            fan,
            surface,
            sphere,
            density,
            normals,
        )?;
        let order: Vec<&Job> = (0..steps as usize).map(|s| &jobs[s % 2]).collect();
        let last = if steps == 0 {
            let fixed = self.upload(
                "relax input",
                if params.mode == MODE_SURFACE {
                    surface
                } else {
                    sphere
                },
            );
            return self.read(&fixed, params.vertex_count as usize);
        } else {
            &jobs[(steps as usize - 1) % 2].output
        };
        self.run_and_read(&order, last, params.vertex_count as usize)
    }

    /// The two jobs of a ping-pong relaxation: `[A → B, B → A]`, where A holds the moving
    /// array (surface or sphere, by mode) at the start.
    #[allow(clippy::too_many_arguments)]
    pub fn relax_ping_pong(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &[Vec4],
        sphere: &[Vec4],
        density: &[f32],
        normals: &[Vec4],
    ) -> Result<[Job; 2], GpuFailure> {
        let n = params.vertex_count as usize;
        let surface_mode = params.mode == MODE_SURFACE;
        let moving = if surface_mode { surface } else { sphere };
        let a = self.upload("ping", &moving[..n]);
        let b = self.upload("pong", &moving[..n]);
        let fixed = self.upload("fixed", if surface_mode { sphere } else { surface });
        let density = self.upload("density", density);
        let job = |from: &Array, to: &Array| {
            let (s, p) = if surface_mode {
                (from, &fixed)
            } else {
                (&fixed, from)
            };
            self.relax_job_into(
                params,
                ring_offsets,
                ring,
                fan,
                s,
                p,
                &density,
                normals,
                to.clone(),
            )
        };
        Ok([job(&a, &b)?, job(&b, &a)?])
    }

    /// Record one `density` dispatch over `surface` (resident).
    pub fn density_job(
        &self,
        ring_offsets: &[u32],
        ring: &[u32],
        surface: &Array,
    ) -> Result<Job, GpuFailure> {
        let n = ring_offsets.len().saturating_sub(1);
        self.check_whole("surface", surface.bytes as usize)?;
        let plan = self.plan(n, &[4, 4], Some((ring_offsets, &[4])))?;
        let pipeline = &self.pipelines.density;
        let (offsets_a, ring_a) = (
            self.upload("ring_offsets", ring_offsets),
            self.upload("ring", ring),
        );
        let out = self.output::<f32>("density out", n);
        let dispatches = plan
            .iter()
            .map(|c| {
                let chunk = self.chunk_uniform(c);
                let (first, count) = (c.first as u64, c.count as u64);
                let slots = (c.slot_end - c.slot_base) as u64;
                let bind_group = self.bind_group(
                    pipeline,
                    &[
                        (1, chunk.as_entire_binding()),
                        (2, offsets_a.window(first, count + 1)),
                        (3, ring_a.window(c.slot_base as u64, slots)),
                        (5, surface.whole()),
                        (10, out.window(first, count)),
                    ],
                );
                Dispatch {
                    pipeline: pipeline.clone(),
                    bind_group,
                    invocations: c.count,
                }
            })
            .collect();
        Ok(Job {
            dispatches,
            output: out,
        })
    }
}
