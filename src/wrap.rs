//! Multi-level shrink wrapping (paper Sect. 4 and 7).
//!
//! Every vertex of every level is a point on M, held as a face of M and barycentric
//! coordinates ([`SurfacePoint`]); applying the same coordinates to M' gives its sphere
//! pre-image, so both views are always at hand and every vertex lies on M by construction.
//!
//! Per level: subdivide (new vertices at edge midpoints, placed on M), then relax with
//! density-weighted umbrella steps, α fading from 1/2 towards 0. Early levels relax the sphere
//! pre-images with weights measured on M and evaluate F (Sect. 7); later levels relax on M
//! itself and project along normal rays through a BVH of M (Sect. 4).
//!
//! The switch between the two is measured, not set: before each split in the sphere domain,
//! every edge's midpoint is placed both ways — by F at the spherical midpoint of its endpoints'
//! pre-images, and by P from the chord midpoint along the edge normal. A projection is
//! *consistent* when it hits a front-facing face of M within half an edge length of the chord
//! and lands within `switch_tolerance` edge lengths of F's answer. Once at least
//! `switch_fraction` of the edges are consistent, S(i) is close enough to M and the remaining
//! levels relax on the surface. From then on, any projection that misses, jumps (moves farther
//! than its limit) or would fold a face falls back: new edge vertices take F's answer, relaxed
//! vertices keep their previous position.

use crate::base::BaseMesh;
use crate::kernels::{
    Kernels, MeshBvh, ProjectRay, RelaxParams, SurfacePoint, Vec4,
    relax::{MODE_SPHERE, MODE_SURFACE},
};
use crate::mesh::Topology;
use crate::subdivide::{self, BaseParam};
use crate::{Error, Result, TriMesh};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Options of the shrink-wrap loop, with documented defaults.
#[derive(Clone, Debug)]
pub struct WrapOptions {
    /// Number of subdivision levels m (S0 … Sm). Default 5.
    pub levels: u32,
    /// Relaxation steps per level in the sphere domain. Default 24.
    pub sphere_steps: u32,
    /// Relaxation steps per level on the surface. Default 16.
    pub surface_steps: u32,
    /// Fraction of consistent edge projections needed to move to the surface. Default 0.98.
    pub switch_fraction: f64,
    /// Largest distance, in edge lengths, between P's and F's midpoint for a consistent
    /// projection. Default 0.35.
    pub switch_tolerance: f64,
}

impl Default for WrapOptions {
    fn default() -> Self {
        Self { levels: 5, sphere_steps: 24, surface_steps: 16, switch_fraction: 0.98, switch_tolerance: 0.35 }
    }
}

/// Where a level was relaxed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    Sphere,
    Surface,
}

/// What happened on one level.
#[derive(Clone, Debug, Serialize)]
pub struct LevelStats {
    pub level: u32,
    pub vertices: usize,
    pub faces: usize,
    pub domain: Domain,
    /// Fraction of consistent edge projections measured before splitting this level (sphere
    /// levels only; the switch criterion).
    pub consistent_fraction: Option<f64>,
    /// New edge vertices placed by F because their projection failed.
    pub split_fallbacks: usize,
    /// Relaxation moves rejected (miss, jump or fold) and kept at the old position.
    pub relax_fallbacks: usize,
    pub seconds: f64,
}

/// The hierarchy S0 … Sm.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// Level k's mesh: vertices on M, faces per the nesting convention of [`subdivide`].
    pub levels: Vec<TriMesh>,
    /// The parameterization of S_m over S0.
    pub param: BaseParam,
    pub stats: Vec<LevelStats>,
}

/// Progress callback: (stage name, done, total).
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// The input mesh M and its sphere image M', in upload form with BVHs.
pub struct Surfaces {
    /// Vertices of M.
    pub surface: Vec<Vec4>,
    /// BVH over M (for `project`).
    pub surface_bvh: MeshBvh,
    /// BVH over M' (for `sphere_eval`).
    pub sphere_bvh: MeshBvh,
}

impl Surfaces {
    pub fn new(mesh: &TriMesh, sphere: &[DVec3]) -> Self {
        let surface: Vec<Vec4> = mesh.positions.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0]).collect();
        let sphere4: Vec<Vec4> = sphere.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0]).collect();
        let (surface_bvh, sphere_bvh) = rayon::join(
            || MeshBvh::new(surface.clone(), &mesh.faces),
            || MeshBvh::new(sphere4, &mesh.faces),
        );
        Self { surface, surface_bvh, sphere_bvh }
    }

    /// The sphere pre-image of a point on M: the same barycentric coordinates on M'.
    #[inline]
    fn pre_image(&self, p: &SurfacePoint) -> Vec4 {
        let f = self.sphere_bvh.faces[p.face as usize];
        let s = &self.sphere_bvh.vertices;
        let (u, v) = (p.uv[0], p.uv[1]);
        let q = v3(s[f[0] as usize]) * (1.0 - u - v) + v3(s[f[1] as usize]) * u + v3(s[f[2] as usize]) * v;
        v4(q.normalize())
    }
}

#[inline]
fn v3(a: Vec4) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}
#[inline]
fn v4(a: Vec3) -> Vec4 {
    [a.x, a.y, a.z, 0.0]
}
#[inline]
fn pos(p: &SurfacePoint) -> Vec3 {
    Vec3::from_array(p.pos)
}

/// The state of one level: connectivity, and each vertex as a point on M with its pre-image.
struct Level {
    faces: Vec<[u32; 3]>,
    topo: Topology,
    points: Vec<SurfacePoint>,
    pre: Vec<Vec4>,
}

impl Level {
    fn new(faces: Vec<[u32; 3]>, points: Vec<SurfacePoint>, pre: Vec<Vec4>) -> Self {
        let topo = Topology::new(points.len(), &faces);
        Self { faces, topo, points, pre }
    }

    fn positions(&self) -> Vec<Vec4> {
        self.points.iter().map(|p| [p.pos[0], p.pos[1], p.pos[2], 0.0]).collect()
    }

    /// Area-weighted vertex normals of the level itself.
    fn normals(&self) -> Vec<Vec4> {
        let mut n = vec![Vec3::ZERO; self.points.len()];
        for &[a, b, c] in &self.faces {
            let (pa, pb, pc) = (pos(&self.points[a as usize]), pos(&self.points[b as usize]), pos(&self.points[c as usize]));
            let fnrm = (pb - pa).cross(pc - pa);
            n[a as usize] += fnrm;
            n[b as usize] += fnrm;
            n[c as usize] += fnrm;
        }
        n.iter().map(|v| v4(v.normalize_or_zero())).collect()
    }

    fn mesh(&self) -> TriMesh {
        TriMesh::new(
            self.points.iter().map(|p| DVec3::new(p.pos[0] as f64, p.pos[1] as f64, p.pos[2] as f64)).collect(),
            self.faces.clone(),
        )
    }
}

/// Run the shrink-wrap loop from the base mesh to level `opts.levels`.
pub fn wrap(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    base: &BaseMesh,
    opts: &WrapOptions,
    progress: Progress,
) -> Result<Hierarchy> {
    let t0 = Instant::now();
    // S0 = F(C).
    let pre: Vec<Vec4> = base.sphere.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32, 0.0]).collect();
    let points = kernels.sphere_eval(&pre, &surfaces.sphere_bvh, &surfaces.surface);
    if let Some(i) = points.iter().position(|p| p.hit == 0) {
        return Err(Error::Pipeline {
            stage: "base mesh",
            message: format!("base vertex {i} could not be located on the sphere map"),
        });
    }
    let mut level = Level::new(base.faces.clone(), points, pre);
    let mut param = BaseParam::base(level.points.len(), &level.faces);
    let mut domain = Domain::Sphere;
    let mut levels = vec![level.mesh()];
    let mut stats = vec![LevelStats {
        level: 0,
        vertices: level.points.len(),
        faces: level.faces.len(),
        domain,
        consistent_fraction: None,
        split_fallbacks: 0,
        relax_fallbacks: 0,
        seconds: t0.elapsed().as_secs_f64(),
    }];
    progress("shrink wrap", 0, opts.levels as usize);
    for k in 1..=opts.levels {
        let t = Instant::now();
        let split = subdivide::split(level.points.len(), &level.faces);
        let (mid, consistent_fraction, split_fallbacks) = place_midpoints(kernels, surfaces, &level, &split.edges, opts);
        if domain == Domain::Sphere && consistent_fraction >= opts.switch_fraction {
            domain = Domain::Surface;
        }
        // In the sphere domain new vertices take F's midpoint; on the surface, P's (with F
        // where P failed).
        let chosen: Vec<SurfacePoint> = match domain {
            Domain::Sphere => mid.iter().map(|m| m.0).collect(),
            Domain::Surface => mid.iter().map(|m| m.1.unwrap_or(m.0)).collect(),
        };
        param = param.refine(&level.faces, &split);
        let mut points = level.points;
        let mut pre = level.pre;
        for p in &chosen {
            pre.push(surfaces.pre_image(p));
        }
        points.extend(chosen);
        level = Level::new(split.faces, points, pre);
        let relax_fallbacks = match domain {
            Domain::Sphere => relax_sphere(kernels, surfaces, &mut level, opts.sphere_steps),
            Domain::Surface => relax_surface(kernels, surfaces, &mut level, opts.surface_steps),
        };
        levels.push(level.mesh());
        stats.push(LevelStats {
            level: k,
            vertices: level.points.len(),
            faces: level.faces.len(),
            domain,
            consistent_fraction: Some(consistent_fraction),
            split_fallbacks: if domain == Domain::Surface { split_fallbacks } else { 0 },
            relax_fallbacks,
            seconds: t.elapsed().as_secs_f64(),
        });
        progress("shrink wrap", k as usize, opts.levels as usize);
    }
    Ok(Hierarchy { levels, param, stats })
}

/// For each edge: F's midpoint, P's midpoint if consistent, and the fraction of consistent
/// edges and the count of inconsistent ones.
fn place_midpoints(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &Level,
    edges: &[[u32; 2]],
    opts: &WrapOptions,
) -> (Vec<(SurfacePoint, Option<SurfacePoint>)>, f64, usize) {
    let queries: Vec<Vec4> = edges
        .par_iter()
        .map(|&[a, b]| v4((v3(level.pre[a as usize]) + v3(level.pre[b as usize])).normalize()))
        .collect();
    let by_f = kernels.sphere_eval(&queries, &surfaces.sphere_bvh, &surfaces.surface);
    let normals = level.normals();
    let rays: Vec<ProjectRay> = edges
        .par_iter()
        .map(|&[a, b]| {
            let (pa, pb) = (pos(&level.points[a as usize]), pos(&level.points[b as usize]));
            let m = (pa + pb) * 0.5;
            let n = (v3(normals[a as usize]) + v3(normals[b as usize])).normalize_or_zero();
            let len = (pb - pa).length();
            ProjectRay { origin: [m.x, m.y, m.z, 0.5 * len], dir: v4(n) }
        })
        .collect();
    let by_p = kernels.project(&rays, &surfaces.surface_bvh);
    let tol = opts.switch_tolerance as f32;
    let out: Vec<(SurfacePoint, Option<SurfacePoint>)> = edges
        .par_iter()
        .enumerate()
        .map(|(e, &[a, b])| {
            let f = by_f[e];
            let p = by_p[e];
            let len = (pos(&level.points[a as usize]) - pos(&level.points[b as usize])).length();
            let ok = p.hit == 1 && f.hit == 1 && (pos(&p) - pos(&f)).length() <= tol * len;
            let f = if f.hit == 1 { f } else { fallback_midpoint(level, a, b) };
            (f, ok.then_some(p))
        })
        .collect();
    let good = out.iter().filter(|m| m.1.is_some()).count();
    let frac = if edges.is_empty() { 1.0 } else { good as f64 / edges.len() as f64 };
    (out, frac, edges.len() - good)
}

/// If even F fails (it cannot on a valid sphere map, but rounding is rounding), take the
/// nearer endpoint's surface point.
fn fallback_midpoint(level: &Level, a: u32, _b: u32) -> SurfacePoint {
    level.points[a as usize]
}

/// Faces whose orientation on the sphere is reversed, as a list of face indices.
fn flipped_on_sphere(level: &Level, pre: &[Vec4]) -> Vec<usize> {
    level
        .faces
        .par_iter()
        .enumerate()
        .filter(|(_, f)| {
            let (a, b, c) = (v3(pre[f[0] as usize]), v3(pre[f[1] as usize]), v3(pre[f[2] as usize]));
            (b - a).cross(c - a).dot(a + b + c) <= 0.0
        })
        .map(|(i, _)| i)
        .collect()
}

/// Sphere-domain relaxation (Sect. 7): umbrella steps on the pre-images with weights measured
/// on M, then p = F(p'). Returns the number of rejected moves.
fn relax_sphere(kernels: &dyn Kernels, surfaces: &Surfaces, level: &mut Level, steps: u32) -> usize {
    let n = level.points.len();
    let mut density = Vec::new();
    let mut moved = Vec::new();
    let mut rejected = 0;
    for step in 0..steps {
        let alpha = 0.5 * (1.0 - step as f32 / steps as f32);
        kernels.density(&level.topo.ring_offsets, &level.topo.ring, &level.positions(), &mut density);
        let params = RelaxParams { vertex_count: n as u32, mode: MODE_SPHERE, alpha, _pad: 0 };
        kernels.relax(&params, &level.topo.ring_offsets, &level.topo.ring, &level.pre, &density, &[], &mut moved);
        let mut keep = vec![false; n];
        for f in flipped_on_sphere(level, &moved) {
            for &v in &level.faces[f] {
                keep[v as usize] = true;
            }
        }
        let evaluated = kernels.sphere_eval(&moved, &surfaces.sphere_bvh, &surfaces.surface);
        for v in 0..n {
            if keep[v] || evaluated[v].hit == 0 {
                rejected += 1;
                continue;
            }
            level.pre[v] = moved[v];
            level.points[v] = evaluated[v];
        }
    }
    rejected
}

/// Surface relaxation (Sect. 4): tangential umbrella steps on M, then P along the vertex
/// normals. Moves that miss, jump or fold a face are rejected. Returns their number.
fn relax_surface(kernels: &dyn Kernels, surfaces: &Surfaces, level: &mut Level, steps: u32) -> usize {
    let n = level.points.len();
    let mut density = Vec::new();
    let mut moved = Vec::new();
    let mut rejected = 0;
    for step in 0..steps {
        let alpha = 0.5 * (1.0 - step as f32 / steps as f32);
        let positions = level.positions();
        let normals = level.normals();
        kernels.density(&level.topo.ring_offsets, &level.topo.ring, &positions, &mut density);
        let params = RelaxParams { vertex_count: n as u32, mode: MODE_SURFACE, alpha, _pad: 0 };
        kernels.relax(&params, &level.topo.ring_offsets, &level.topo.ring, &positions, &density, &normals, &mut moved);
        // A relaxed vertex may move at most about half its average edge length along the normal.
        let rays: Vec<ProjectRay> = (0..n)
            .into_par_iter()
            .map(|v| {
                let m = moved[v];
                ProjectRay { origin: [m[0], m[1], m[2], 0.5 * density[v].max(1e-12)], dir: normals[v] }
            })
            .collect();
        let hits = kernels.project(&rays, &surfaces.surface_bvh);
        let mut candidate: Vec<SurfacePoint> =
            (0..n).map(|v| if hits[v].hit == 1 { hits[v] } else { level.points[v] }).collect();
        let mut rejected_now: Vec<bool> = (0..n).map(|v| hits[v].hit == 0).collect();
        // Reject moves that turn a face over (its normal against the old one).
        for _ in 0..4 {
            let bad = folded_faces(&level.faces, &level.points, &candidate);
            if bad.is_empty() {
                break;
            }
            for f in bad {
                for &v in &level.faces[f] {
                    candidate[v as usize] = level.points[v as usize];
                    rejected_now[v as usize] = true;
                }
            }
        }
        rejected += rejected_now.iter().filter(|&&r| r).count();
        for v in 0..n {
            if !rejected_now[v] {
                level.pre[v] = surfaces.pre_image(&candidate[v]);
            }
        }
        level.points = candidate;
    }
    rejected
}

/// Faces whose normal after the move points against their normal before it (or vanishes).
fn folded_faces(faces: &[[u32; 3]], before: &[SurfacePoint], after: &[SurfacePoint]) -> Vec<usize> {
    faces
        .par_iter()
        .enumerate()
        .filter(|(_, f)| {
            let n = |p: &[SurfacePoint]| {
                let (a, b, c) = (pos(&p[f[0] as usize]), pos(&p[f[1] as usize]), pos(&p[f[2] as usize]));
                (b - a).cross(c - a)
            };
            let (n0, n1) = (n(before), n(after));
            n1.dot(n0) <= 0.0 && n0.length_squared() > 0.0
        })
        .map(|(i, _)| i)
        .collect()
}
