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
//! The switch between the two is measured, not set: before each split, every edge's
//! midpoint is placed both ways — by F at the spherical midpoint of its endpoints' pre-images,
//! and by P from the chord midpoint along M's mean normal at the endpoints. A projection is
//! *consistent* when the endpoints' normals on M agree, it hits a front-facing face of M
//! within half an edge length, and the hit lies in the edge's lens (no farther than the edge
//! length from either endpoint). Once at least `switch_fraction` of the edges are consistent,
//! S(i) is close enough to M and this and the remaining levels relax on the surface; new edge
//! vertices whose projection is inconsistent take F's answer.
//!
//! On the surface, each step computes the umbrella-and-shape target of every vertex in the
//! tangent plane of S (kernel `relax`), and brings it back onto M two ways: P along M's normal
//! (kernel `project`) and a walk along M by the same displacement (kernel `walk`). P's point is
//! taken where the two agree; where P misses or jumps to another sheet, the walk's. The moves
//! are then applied one colour class at a time (no two neighbours move together), and a move
//! is taken only if every face around the vertex still faces the way M does and stays
//! positively oriented on the sphere, and if it passes the coverage bound
//! ([`WrapOptions::fidelity`]): every vertex of M is owned by the face of S whose pre-image
//! holds its pre-image, and the excess over the bound of their distances to their faces may
//! not grow. A move that fails is retried at half and a quarter of its length. Every level
//! (by default; the finest always) ends with a local repair of slivers and folds (shape
//! optimisation in the sphere domain under the same checks, see
//! [`WrapOptions::repair_sweeps`]), the finest one with moves that remove folded edges as well,
//! and then with vertices snapped onto M's corners and tips ([`snap`]).

use crate::base::BaseMesh;
use crate::kernels::{
    Kernels, MeshBvh, ProjectRay, RelaxParams, SurfacePoint, Vec4,
    relax::{MODE_SPHERE, MODE_SURFACE},
    sphere_eval::hinted,
    vec4s, walk,
};
use crate::mesh::Topology;
use crate::subdivide::{self, BaseParam};
use crate::{Error, Result, TriMesh};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

pub mod snap;

/// Options of the shrink-wrap loop, with documented defaults.
#[derive(Clone, Debug)]
pub struct WrapOptions {
    /// Number of subdivision levels m (S0 … Sm). Default 5.
    pub levels: u32,
    /// Relaxation steps per level in the sphere domain. Default 24.
    pub sphere_steps: u32,
    /// Sweeps of shape optimisation in the sphere domain after the umbrella steps of each
    /// sphere level (and on S0); `--shape-sweeps` on the command line. Improves angles and
    /// trades away some distance on protrusions. Measured at level 5 with 5 sweeps, other
    /// options at their defaults (coverage bound; the base choice when it ranked by shape
    /// alone): armadillo 1st-percentile
    /// angle 5.6° → 6.5°, faces under 5° 143 → 57, Hausdorff 1.28% → 1.37%; horse faces under
    /// 5° 567 → 186, folded edges 73 → 49, Hausdorff 0.99% → 1.20%; hammer 20.5° → 24.6°; spot
    /// 22.0° → 25.3°, Hausdorff 0.24% → 0.30%. Sweeps on the finer sphere levels only (from
    /// level 2 or 3) cost more distance, not less (armadillo 1.80%, 1.95%). Default 0 (off).
    pub sphere_shape_sweeps: u32,
    /// Relaxation steps per surface level below the finest. Default 60 (measured at level 5,
    /// 30 → 60 with 30 on the finest level: hammer 1st-percentile angle 18.4° → 20.5° and
    /// spot 20.4° → 22.0° (both on sampled bases); armadillo, horse and knight the same to
    /// within noise).
    pub surface_steps: u32,
    /// Relaxation steps on the finest level, when it is a surface level. Default 20. Measured
    /// at level 5, 30 → 20 (Hausdorff; faces under 5°; folded edges): knight 0.69% → 0.65%,
    /// 580 → 553, 27 → 29; scorpion 0.98% → 0.77%, 26674 → 26899, 3763 → 3747; horse 0.95%
    /// → 0.94%, 80 → 75, 5 → 6; armadillo 0.47% → 0.47%, 460 → 478, 32 → 26; spot 0.26% →
    /// 0.27%, hammer 0.26% → 0.26%, fandisk 0.33% → 0.32%, igea the same, 1st-percentile
    /// angles within 0.2°. Armadillo at level 6 took 24.0 s and 25.8 s with 30, 21.0 s and
    /// 21.9 s with 20 (alternated; level 6 9.1 → 7.4 s; Hausdorff 0.39% → 0.37%, faces under
    /// 5° 2177 → 2151, folded edges 22 → 35). 60 changed the angles by noise and took horse's
    /// Hausdorff distance from 0.99% to 1.003%, for twice the time of the most expensive level.
    pub finest_surface_steps: u32,
    /// Weight of the shape term (equilateral targets) against the density-weighted umbrella
    /// in the surface relaxation, 0..1. The umbrella alone is affine-invariant and keeps the
    /// stretch the sphere map leaves; the shape term undoes some of it. Default 0.5.
    pub surface_shape: f32,
    /// On a surface level, the farthest a vertex may wander from where the level started, in
    /// average edge lengths; 0 = no limit. Before the coverage bound (`fidelity`) this was what
    /// kept the membrane on thin protrusions (horse.ply: Hausdorff 6.8% with no limit, 1.9% at
    /// 0.5); with it, a limit of 0.5 changes level-5 results only within noise. Default 0.
    pub surface_leash: f32,
    /// Sweeps of local repair on the finest level (and on every level, see
    /// `repair_every_level`): the sphere-domain shape optimisation, run only
    /// on vertices near a face with an angle under `repair_angle` or a folded edge (and their
    /// 1-rings), under the same coverage bound as the surface relaxation. Without the bound it
    /// cost fidelity (armadillo level 5: Hausdorff 2.6% → 3.9%); with it, 30 sweeps at 20°
    /// keep Hausdorff at 1.6% and take folded edges 438 → 82, faces under 5° 542 → 237.
    /// Default 30; 0 turns it off.
    pub repair_sweeps: u32,
    /// See `repair_sweeps`. Default 20°.
    pub repair_angle: f32,
    /// Run the repair after every level, not only the finest (our addition). Slivers and folds
    /// are born at the first splits (horse: the share of faces under 5° is the same on levels 1
    /// to 5), and a later level only subdivides them. Measured at level 5, together with the
    /// untangling energy and the fold rule of the repair (see `optimize_sphere`), on the
    /// bases chosen without it: faces under 5° horse 567 → 86, armadillo 1325 → 461, knight
    /// 2197 → 861; folded edges horse 73 → 5, armadillo 450 → 33, knight 501 → 114; the
    /// 1st-percentile angle spot 22.0° → 25.3°, hammer 20.5° → 24.9°, fandisk 25.3° → 32.7°.
    /// The base choice probes without it, then probes its winner with it, and keeps it only
    /// if that probe meets as many fidelity goals (see `remesh::choose_base`). Default true.
    pub repair_every_level: bool,
    /// Weight of a tether, energy `tether · (distance moved / edge length)²`, that ties each
    /// repaired vertex to where the repair found it. Default 0 (off).
    pub repair_tether: f32,
    /// Fraction of consistent edge projections needed to move to the surface. Default 0.95.
    pub switch_fraction: f64,
    /// Apply the coverage bound (`fidelity`) and the fold and orientation checks to the
    /// sphere-domain levels too (moves applied one colour class at a time). Protrusions are
    /// lost at the coarse sphere levels otherwise, where no later level can win them back.
    /// Measured at level 5, off → on: Hausdorff knight 1.75% → 0.94%, horse 1.22% → 0.99%,
    /// armadillo 1.51% → 1.28%, scorpion 0.80% → 0.72%; patch-area CV knight 0.40 → 0.27,
    /// scorpion 0.56 → 0.39; spot's 1st-percentile angle 19.5° → 20.3°. Default true.
    pub sphere_fidelity: bool,
    /// Keep the vertices of S0 where the base stage put them (its equal-area layout), on
    /// every level, the surface-domain levels, the repair and the snap included. Measured at
    /// level 5 with the default base choice, off → on: patch-area CV knight 0.264 → 0.259,
    /// scorpion 0.330 → 0.324; it costs shape (knight: faces under 5° 580 → 651, folded
    /// edges 27 → 102), and on hammer the choice then takes the grown 24-face base (CV 0.236
    /// → 0.327, 1st-percentile angle 24.9° → 5.3°). Default false; the base choice
    /// (`remesh::choose_base`) also probes a winner pinned when it misses the patch-area goal.
    pub pin_base: bool,
    /// After the finest level, move vertices of S onto the vertices of M they leave farthest
    /// uncovered: corners, tips (see [`snap`]). Default true.
    pub snap: bool,
    /// Coverage bound of the surface relaxation and the repair, relative to M's diagonal
    /// (our addition). Every vertex of M (with `cover_edges`, every point of
    /// [`Surfaces::cover`]) belongs to the face of S whose sphere pre-image holds its own
    /// pre-image; a move of a vertex of S is taken only if the sum, over the vertices
    /// of M its faces own, of the squared excess of their distance to their face over this
    /// bound does not grow. Tangential relaxation otherwise slides S off thin protrusions
    /// (level 5: armadillo Hausdorff 4.2% → 1.8%, horse 8.4% → 1.2% with the bound at 0.005;
    /// 0.003 lowers RMS further, armadillo 0.100% → 0.093%, horse 0.081% → 0.070%, at about the
    /// same angles and time). 0 = unchecked. Default 0.003.
    pub fidelity: f32,
    /// Patch balancing in the sphere domain (our addition): each vertex's umbrella weight is
    /// multiplied by (A / Ā)^γ, where A is the area of M held by the base patches of its faces
    /// (averaged over them) and Ā the mean patch area, so that a patch boundary moves into
    /// the larger patch. This is γ; 0 = off. The weights of eq. (1) equalise edge lengths on
    /// M, and a strip patch along a thin part keeps short edges across it and a small area
    /// whatever its length; this weighs the patches themselves. Used by the second opinion
    /// `remesh::FinishedRole::Balanced`: measured at level 5 with γ = 1 on every base, the
    /// patch-area CV of scorpion in a random pose 0.374 → 0.293 and of the coil 0.578 →
    /// 0.415, but the choice among the bases then changed on horse and armadillo, whose
    /// Hausdorff distances grew. Default 0.
    pub patch_balance: f32,
    /// Keep the points along M's long edges ([`Surfaces::cover_edges`]) under the coverage
    /// bound too, not only M's vertices, and let a snap that cannot move a corner all the way
    /// onto a vertex of M move it part of the way (our addition). Used by the second opinion
    /// `remesh::FinishedRole::Covered`. Measured at level 5: the 0.2% plate's Hausdorff
    /// distance 1.18% → 0.69% (its rim lies between M's vertices). Default false.
    pub cover_edges: bool,
}

impl Default for WrapOptions {
    fn default() -> Self {
        Self {
            levels: 5,
            sphere_steps: 24,
            sphere_shape_sweeps: 0,
            surface_steps: 60,
            finest_surface_steps: 20,
            surface_shape: 0.5,
            surface_leash: 0.0,
            repair_sweeps: 30,
            repair_every_level: true,
            repair_angle: 20.0,
            repair_tether: 0.0,
            switch_fraction: 0.95,
            pin_base: false,
            snap: true,
            sphere_fidelity: true,
            fidelity: 0.003,
            patch_balance: 0.0,
            cover_edges: false,
        }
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
    /// Fraction of consistent edge projections, measured on the level below before it was
    /// split into this one (the switch criterion; none for level 0).
    pub consistent_fraction: Option<f64>,
    /// New edge vertices placed by F because their projection was inconsistent (surface
    /// levels).
    pub split_fallbacks: usize,
    /// Relaxation moves, summed over the steps, that fell back (a miss, jump or leash to the
    /// sphere step; a fold to staying put).
    pub relax_fallbacks: usize,
    /// Vertices moved onto corners and tips of M (the finest level, see [`snap`]).
    pub snapped: usize,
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
    /// Area-weighted vertex normals of M, interpolated to give M's normal at any point.
    pub normals: Vec<Vec4>,
    /// Face adjacency of M (for `walk`).
    pub adjacency: Vec<[u32; 4]>,
    /// Length of M's bounding-box diagonal.
    pub diagonal: f32,
    /// The points of M the coverage bound keeps near S ([`WrapOptions::fidelity`]): M's
    /// vertices, then points along M's edges that are longer than the finest level's edges
    /// ([`Surfaces::cover_edges`]), as positions on M.
    pub cover: Vec<Vec4>,
    /// The sphere pre-images of [`Surfaces::cover`], in the same order.
    pub cover_sphere: Vec<Vec4>,
}

impl Surfaces {
    pub fn new(mesh: &TriMesh, sphere: &[DVec3]) -> Self {
        let surface = vec4s(&mesh.positions);
        let sphere4 = vec4s(sphere);
        let (surface_bvh, sphere_bvh) = rayon::join(
            || MeshBvh::new(surface.clone(), &mesh.faces),
            || MeshBvh::new(sphere4, &mesh.faces),
        );
        let normals = mesh
            .vertex_normals()
            .iter()
            .map(|n| [n.x as f32, n.y as f32, n.z as f32, 0.0])
            .collect();
        let adjacency = walk::adjacency(&surface_bvh.faces);
        let (lo, hi) = surface.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(v3(*p)), hi.max(v3(*p))),
        );
        Self {
            diagonal: (hi - lo).length(),
            cover: surface.clone(),
            cover_sphere: sphere_bvh.vertices.clone(),
            surface,
            surface_bvh,
            sphere_bvh,
            normals,
            adjacency,
        }
    }

    /// Adds points along every edge of M longer than `spacing` to the coverage set, evenly
    /// spaced no farther apart than `spacing`. Where M is coarser than S's finest level, S
    /// can cut across an edge of M between its vertices, the rim of a thin plate or a
    /// knife edge, while every vertex of M stays covered.
    pub fn cover_edges(&mut self, spacing: f32) {
        self.cover.truncate(self.surface.len());
        self.cover_sphere.truncate(self.surface.len());
        if spacing.is_nan() || spacing <= 0.0 {
            return;
        }
        let mut edges: Vec<(u32, u32)> = self
            .surface_bvh
            .faces
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let (p, s) = (&self.surface, &self.sphere_bvh.vertices);
        for (a, b) in edges {
            let (a, b) = (a as usize, b as usize);
            let len = (v3(p[b]) - v3(p[a])).length();
            let k = (len / spacing).ceil() as usize;
            for i in 1..k {
                let t = i as f32 / k as f32;
                self.cover.push(v4(v3(p[a]) * (1.0 - t) + v3(p[b]) * t));
                self.cover_sphere
                    .push(v4((v3(s[a]) * (1.0 - t) + v3(s[b]) * t).normalize()));
            }
        }
    }

    /// F at points of the sphere, as positions on M (f64, for the base mesh stage).
    pub fn evaluate(&self, kernels: &dyn Kernels, pts: &[DVec3]) -> Vec<DVec3> {
        let q = vec4s(pts);
        kernels
            .sphere_eval(&q, &self.sphere_bvh, &self.surface)
            .iter()
            .map(|r| DVec3::new(r.pos[0] as f64, r.pos[1] as f64, r.pos[2] as f64))
            .collect()
    }

    /// M's (interpolated, unit) normal at a point on M.
    #[inline]
    pub fn normal_at(&self, p: &SurfacePoint) -> Vec3 {
        let f = self.surface_bvh.faces[p.face as usize];
        let n = &self.normals;
        let (u, v) = (p.uv[0], p.uv[1]);
        let q = v3(n[f[0] as usize]) * (1.0 - u - v)
            + v3(n[f[1] as usize]) * u
            + v3(n[f[2] as usize]) * v;
        q.normalize_or_zero()
    }

    /// The sphere pre-image of a point on M: the same barycentric coordinates on M'.
    #[inline]
    fn pre_image(&self, p: &SurfacePoint) -> Vec4 {
        let f = self.sphere_bvh.faces[p.face as usize];
        let s = &self.sphere_bvh.vertices;
        let (u, v) = (p.uv[0], p.uv[1]);
        let q = v3(s[f[0] as usize]) * (1.0 - u - v)
            + v3(s[f[1] as usize]) * u
            + v3(s[f[2] as usize]) * v;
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
    /// For each ring slot, the opposite edge of one incident face (see `relax`).
    fan: Vec<[u32; 2]>,
    points: Vec<SurfacePoint>,
    pre: Vec<Vec4>,
    /// Colour classes: no two vertices of a class are neighbours.
    classes: Vec<Vec<u32>>,
    /// For each ring slot, the face whose opposite edge `fan` holds.
    fan_face: Vec<u32>,
    /// Vertices that do not move: those of S0 under `WrapOptions::pin_base`, and those
    /// snapped onto M's corners and tips ([`snap`], on the finest level) in an earlier round.
    held: Vec<bool>,
    /// The coverage bound keeps all of [`Surfaces::cover`], not only M's vertices
    /// (`WrapOptions::cover_edges`).
    cover_edges: bool,
}

impl Level {
    fn new(faces: Vec<[u32; 3]>, points: Vec<SurfacePoint>, pre: Vec<Vec4>) -> Self {
        let topo = Topology::new(points.len(), &faces);
        let fan = topo.fan(&faces);
        let classes = colour_classes(&topo, points.len());
        let mut fill: Vec<u32> = topo.ring_offsets[..points.len()].to_vec();
        let mut fan_face = vec![0u32; topo.ring.len()];
        for (fi, f) in faces.iter().enumerate() {
            for &v in f {
                let slot = fill[v as usize];
                if slot < topo.ring_offsets[v as usize + 1] {
                    fan_face[slot as usize] = fi as u32;
                    fill[v as usize] += 1;
                }
            }
        }
        Self {
            held: vec![false; points.len()],
            cover_edges: false,
            fan_face,
            faces,
            topo,
            fan,
            points,
            pre,
            classes,
        }
    }

    fn positions(&self) -> Vec<Vec4> {
        self.points
            .iter()
            .map(|p| [p.pos[0], p.pos[1], p.pos[2], 0.0])
            .collect()
    }

    /// Area-weighted vertex normals of the level itself.
    fn normals(&self) -> Vec<Vec4> {
        let mut n = vec![Vec3::ZERO; self.points.len()];
        for &[a, b, c] in &self.faces {
            let (pa, pb, pc) = (
                pos(&self.points[a as usize]),
                pos(&self.points[b as usize]),
                pos(&self.points[c as usize]),
            );
            let fnrm = (pb - pa).cross(pc - pa);
            n[a as usize] += fnrm;
            n[b as usize] += fnrm;
            n[c as usize] += fnrm;
        }
        n.iter().map(|v| v4(v.normalize_or_zero())).collect()
    }

    fn mesh(&self) -> TriMesh {
        TriMesh::new(
            self.points
                .iter()
                .map(|p| DVec3::new(p.pos[0] as f64, p.pos[1] as f64, p.pos[2] as f64))
                .collect(),
            self.faces.clone(),
        )
    }
}

impl WrapOptions {
    /// Whether the finest level is snapped onto M's corners and tips: `snap`, and the
    /// coverage bound that the snap keeps (`fidelity`) is on.
    pub fn snaps(&self) -> bool {
        self.snap && self.fidelity > 0.0
    }
}

/// Tuning hook for experiments: `SHRINKWRAP_WRAP=key=value,...` overrides options.
fn opts_from_env(opts: &WrapOptions) -> WrapOptions {
    let mut o = opts.clone();
    if let Ok(s) = std::env::var("SHRINKWRAP_WRAP") {
        for kv in s.split(',') {
            let Some((k, v)) = kv.split_once('=') else {
                continue;
            };
            let Ok(x) = v.parse::<f64>() else { continue };
            match k {
                "sphere_steps" => o.sphere_steps = x as u32,
                "sphere_shape_sweeps" => o.sphere_shape_sweeps = x as u32,
                "surface_steps" => o.surface_steps = x as u32,
                "finest_steps" => o.finest_surface_steps = x as u32,
                "shape" => o.surface_shape = x as f32,
                "leash" => o.surface_leash = x as f32,
                "repair" => o.repair_sweeps = x as u32,
                "repair_angle" => o.repair_angle = x as f32,
                "repair_every_level" => o.repair_every_level = x != 0.0,
                "switch" => o.switch_fraction = x,
                "fidelity" => o.fidelity = x as f32,
                "pin" => o.pin_base = x > 0.0,
                "snap" => o.snap = x > 0.0,
                "sphere_fidelity" => o.sphere_fidelity = x > 0.0,
                "patch_balance" => o.patch_balance = x as f32,
                "cover_edges" => o.cover_edges = x > 0.0,
                _ => {}
            }
        }
    }
    o
}

/// Run the shrink-wrap loop from the base mesh to level `opts.levels`.
pub fn wrap(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    base: &BaseMesh,
    opts: &WrapOptions,
    progress: Progress,
) -> Result<Hierarchy> {
    let mut w = Wrapping::new(kernels, surfaces, base, opts)?;
    w.advance_to(w.opts.levels, progress);
    Ok(w.finish())
}

/// The shrink-wrap loop, one level at a time: [`wrap`] runs it to the end; the base-mesh
/// choice runs several to a probe level and carries on with the best (the loop is
/// deterministic, so stopping and resuming gives the same hierarchy as one run).
pub struct Wrapping<'a> {
    kernels: &'a dyn Kernels,
    surfaces: &'a Surfaces,
    /// The options, with any `SHRINKWRAP_WRAP` overrides applied.
    pub opts: WrapOptions,
    level: Level,
    param: BaseParam,
    domain: Domain,
    levels: Vec<TriMesh>,
    stats: Vec<LevelStats>,
    base_vertices: usize,
}

impl<'a> Wrapping<'a> {
    /// S0 = F(C), shape-optimised if asked.
    pub fn new(
        kernels: &'a dyn Kernels,
        surfaces: &'a Surfaces,
        base: &BaseMesh,
        opts: &WrapOptions,
    ) -> Result<Self> {
        let opts = opts_from_env(opts);
        let t0 = Instant::now();
        let pre = vec4s(&base.sphere);
        let points = kernels.sphere_eval(&pre, &surfaces.sphere_bvh, &surfaces.surface);
        if let Some(i) = points.iter().position(|p| p.hit == 0) {
            return Err(Error::Pipeline {
                stage: "base mesh",
                message: format!("base vertex {i} could not be located on the sphere map"),
            });
        }
        let mut level = Level::new(base.faces.clone(), points, pre);
        level.cover_edges = opts.cover_edges;
        shape_sweeps(kernels, surfaces, &mut level, &opts);
        let base_vertices = level.points.len();
        let param = BaseParam::base(level.points.len(), &level.faces);
        let domain = Domain::Sphere;
        let levels = vec![level.mesh()];
        let stats = vec![LevelStats {
            level: 0,
            vertices: level.points.len(),
            faces: level.faces.len(),
            domain,
            consistent_fraction: None,
            split_fallbacks: 0,
            relax_fallbacks: 0,
            snapped: 0,
            seconds: t0.elapsed().as_secs_f64(),
        }];
        Ok(Self {
            kernels,
            surfaces,
            opts,
            level,
            param,
            domain,
            levels,
            stats,
            base_vertices,
        })
    }

    /// The finest level built so far.
    pub fn level(&self) -> u32 {
        self.levels.len() as u32 - 1
    }

    /// The finest level built so far, as a mesh.
    pub fn finest(&self) -> &TriMesh {
        self.levels.last().expect("level 0 exists")
    }

    /// Advance to level `k` (no further than `opts.levels`), reporting each level done.
    pub fn advance_to(&mut self, k: u32, progress: Progress) {
        let total = self.opts.levels as usize;
        progress("shrink wrap", self.level() as usize, total);
        while self.level() < k.min(self.opts.levels) {
            self.advance();
            progress("shrink wrap", self.level() as usize, total);
        }
    }

    /// Split and relax one more level (with the final repair on level `opts.levels`).
    fn advance(&mut self) {
        let (kernels, surfaces, opts) = (self.kernels, self.surfaces, &self.opts);
        let k = self.level() + 1;
        let t = Instant::now();
        let level = std::mem::replace(
            &mut self.level,
            Level::new(Vec::new(), Vec::new(), Vec::new()),
        );
        let split = subdivide::split(level.points.len(), &level.faces);
        let (mid, consistent_fraction, split_fallbacks) =
            place_midpoints(kernels, surfaces, &level, &split.edges);
        if self.domain == Domain::Sphere && consistent_fraction >= opts.switch_fraction {
            self.domain = Domain::Surface;
        }
        let domain = self.domain;
        // In the sphere domain new vertices take F's midpoint; on the surface, P's (with F
        // where P failed).
        let chosen: Vec<SurfacePoint> = match domain {
            Domain::Sphere => mid.iter().map(|m| m.0).collect(),
            Domain::Surface => mid.iter().map(|m| m.1.unwrap_or(m.0)).collect(),
        };
        self.param = self.param.refine(&level.faces, &split);
        let mut points = level.points;
        let mut pre = level.pre;
        for p in &chosen {
            pre.push(surfaces.pre_image(p));
        }
        points.extend(chosen);
        let coarse_held = level.held;
        let mut level = Level::new(split.faces, points, pre);
        level.held[..coarse_held.len()].copy_from_slice(&coarse_held);
        level.cover_edges = opts.cover_edges;
        if opts.pin_base {
            level.held[..self.base_vertices].fill(true);
        }
        let relax_fallbacks = match domain {
            Domain::Sphere => {
                let r = relax_sphere(
                    kernels,
                    surfaces,
                    &mut level,
                    opts.sphere_steps,
                    if opts.sphere_fidelity {
                        opts.fidelity
                    } else {
                        0.0
                    },
                    (opts.patch_balance > 0.0).then_some((k, opts.patch_balance)),
                );
                shape_sweeps(kernels, surfaces, &mut level, opts);
                r
            }
            Domain::Surface => {
                let steps = if k == opts.levels {
                    opts.finest_surface_steps
                } else {
                    opts.surface_steps
                };
                relax_surface(kernels, surfaces, &mut level, opts, steps)
            }
        };
        if (k == opts.levels || opts.repair_every_level) && opts.repair_sweeps > 0 {
            let mask = repair_mask(&level, opts.repair_angle);
            optimize_sphere(
                kernels,
                surfaces,
                &mut level,
                opts.repair_sweeps,
                Some(&mask),
                MoveRules {
                    tether: opts.repair_tether,
                    fidelity: (opts.fidelity > 0.0).then_some(opts.fidelity * surfaces.diagonal),
                    fix_folds: k == opts.levels,
                },
            );
        }
        let snapped = if k == opts.levels && opts.snaps() {
            snap::salient(
                kernels,
                surfaces,
                &mut level,
                opts.fidelity * surfaces.diagonal,
            )
        } else {
            0
        };
        self.levels.push(level.mesh());
        self.stats.push(LevelStats {
            level: k,
            vertices: level.points.len(),
            faces: level.faces.len(),
            domain,
            consistent_fraction: Some(consistent_fraction),
            split_fallbacks: if domain == Domain::Surface {
                split_fallbacks
            } else {
                0
            },
            relax_fallbacks,
            snapped,
            seconds: t.elapsed().as_secs_f64(),
        });
        self.level = level;
    }

    /// The hierarchy built so far.
    pub fn finish(self) -> Hierarchy {
        Hierarchy {
            levels: self.levels,
            param: self.param,
            stats: self.stats,
        }
    }
}

/// The optional sphere-domain shape sweeps of a level (`WrapOptions::sphere_shape_sweeps`).
fn shape_sweeps(kernels: &dyn Kernels, surfaces: &Surfaces, level: &mut Level, opts: &WrapOptions) {
    optimize_sphere(
        kernels,
        surfaces,
        level,
        opts.sphere_shape_sweeps,
        None,
        MoveRules {
            tether: 0.0,
            fidelity: (opts.fidelity > 0.0).then_some(opts.fidelity * surfaces.diagonal),
            fix_folds: false,
        },
    );
}

/// For each edge: F's midpoint, and P's midpoint if it is consistent; with the fraction of
/// consistent edges and the count of inconsistent ones.
///
/// P's midpoint projects the chord midpoint along M's mean normal at the two endpoints. It is
/// consistent when the endpoints' normals on M agree (dot > 0, the edge does not span a fold),
/// the ray hits a front-facing face within half an edge length, and the hit lies in the lens
/// of the edge (no farther than the edge length from either endpoint): otherwise S(i) is still
/// too far from M here for P to be trusted.
fn place_midpoints(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &Level,
    edges: &[[u32; 2]],
) -> (Vec<(SurfacePoint, Option<SurfacePoint>)>, f64, usize) {
    let queries: Vec<Vec4> = edges
        .par_iter()
        .map(|&[a, b]| {
            let q = (v3(level.pre[a as usize]) + v3(level.pre[b as usize])).normalize();
            hinted(q, level.points[a as usize].face)
        })
        .collect();
    let by_f = kernels.sphere_eval(&queries, &surfaces.sphere_bvh, &surfaces.surface);
    let normals: Vec<Vec3> = level
        .points
        .par_iter()
        .map(|p| surfaces.normal_at(p))
        .collect();
    let rays: Vec<ProjectRay> = edges
        .par_iter()
        .map(|&[a, b]| {
            let (pa, pb) = (
                pos(&level.points[a as usize]),
                pos(&level.points[b as usize]),
            );
            let m = (pa + pb) * 0.5;
            let n = (normals[a as usize] + normals[b as usize]).normalize_or_zero();
            let len = (pb - pa).length();
            ProjectRay {
                origin: [m.x, m.y, m.z, 0.5 * len],
                dir: v4(n),
            }
        })
        .collect();
    let by_p = kernels.project(&rays, &surfaces.surface_bvh);
    let out: Vec<(SurfacePoint, Option<SurfacePoint>)> = edges
        .par_iter()
        .enumerate()
        .map(|(e, &[a, b])| {
            let (f, p) = (by_f[e], by_p[e]);
            let (pa, pb) = (
                pos(&level.points[a as usize]),
                pos(&level.points[b as usize]),
            );
            let len = (pb - pa).length();
            let h = pos(&p);
            let ok = p.hit == 1
                && normals[a as usize].dot(normals[b as usize]) > 0.0
                && (h - pa).length() <= len
                && (h - pb).length() <= len;
            let f = if f.hit == 1 {
                f
            } else {
                level.points[a as usize]
            };
            (f, ok.then_some(p))
        })
        .collect();
    let good = out.iter().filter(|m| m.1.is_some()).count();
    let frac = if edges.is_empty() {
        1.0
    } else {
        good as f64 / edges.len() as f64
    };
    (out, frac, edges.len() - good)
}

/// Orientation of the sphere triangle (a, b, c) about the centre: positive when it is
/// counter-clockwise seen from outside.
#[inline]
fn sphere_orientation(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    (b - a).cross(c - a).dot(a + b + c)
}

/// Faces whose orientation on the sphere is reversed, as a list of face indices.
fn flipped_on_sphere(level: &Level, pre: &[Vec4]) -> Vec<usize> {
    level
        .faces
        .par_iter()
        .enumerate()
        .filter(|(_, f)| {
            sphere_orientation(
                v3(pre[f[0] as usize]),
                v3(pre[f[1] as usize]),
                v3(pre[f[2] as usize]),
            ) <= 0.0
        })
        .map(|(i, _)| i)
        .collect()
}

/// One sphere-domain umbrella step of the pre-images (weights measured on M), evaluated by F.
/// Returns the moved pre-images and their points on M (`hit == 0` where F failed).
fn sphere_step(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &Level,
    positions: &[Vec4],
    density: &[f32],
    alpha: f32,
) -> (Vec<Vec4>, Vec<SurfacePoint>) {
    let n = level.points.len();
    let mut moved = Vec::new();
    let params = RelaxParams {
        vertex_count: n as u32,
        mode: MODE_SPHERE,
        alpha,
        shape: 0.0,
    };
    // MODE_SPHERE reads no normals.
    kernels.relax(
        &params,
        &level.topo.ring_offsets,
        &level.topo.ring,
        &level.fan,
        positions,
        &level.pre,
        density,
        &[],
        &mut moved,
    );
    // Each moved pre-image is looked for first in the face of M' its vertex is in.
    let queries: Vec<Vec4> = (moved.par_iter().zip(&level.points))
        .map(|(&m, p)| hinted(v3(m), p.face))
        .collect();
    let mut evaluated = kernels.sphere_eval(&queries, &surfaces.sphere_bvh, &surfaces.surface);
    for f in flipped_on_sphere(level, &moved) {
        for &v in &level.faces[f] {
            evaluated[v as usize].hit = 0;
        }
    }
    (moved, evaluated)
}

/// Sphere-domain relaxation (Sect. 7): umbrella steps on the pre-images with weights measured
/// on M, then p = F(p'). `balance` is (level k, γ) where the weights are also balanced
/// between base patches ([`WrapOptions::patch_balance`]). Returns the number of rejected moves.
fn relax_sphere(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &mut Level,
    steps: u32,
    fidelity: f32,
    balance: Option<(u32, f32)>,
) -> usize {
    let mut density = Vec::new();
    let vertex_areas = balance.map(|_| vertex_areas(surfaces)).unwrap_or_default();
    let mut rejected = 0;
    let tau = fidelity * surfaces.diagonal;
    let mut owner = if fidelity > 0.0 {
        locate_cover(kernels, surfaces, level)
    } else {
        Vec::new()
    };
    let mut err = owner_errors(surfaces, level, &owner);
    for step in 0..steps {
        let alpha = 0.5 * (1.0 - step as f32 / steps as f32);
        let positions = level.positions();
        kernels.density(
            &level.topo.ring_offsets,
            &level.topo.ring,
            &positions,
            &mut density,
        );
        if let Some((k, gamma)) = balance {
            let factors = patch_balance(kernels, surfaces, level, &vertex_areas, k, gamma);
            density.iter_mut().zip(&factors).for_each(|(d, f)| *d *= f);
        }
        let (moved, evaluated) = sphere_step(kernels, surfaces, level, &positions, &density, alpha);
        if fidelity > 0.0 {
            // Under the coverage bound: one colour class at a time, with the checks.
            let mut pending: Vec<bool> = (0..level.points.len())
                .map(|v| !level.held[v] && evaluated[v].hit == 1)
                .collect();
            let asked = pending.iter().filter(|&&p| p).count();
            let mut normals = m_normals(surfaces, &level.points);
            apply_in_classes(
                surfaces,
                level,
                &evaluated,
                &mut pending,
                &mut normals,
                &mut owner,
                &mut err,
                tau,
            );
            rejected += level.points.len() - asked + pending.iter().filter(|&&p| p).count();
            continue;
        }
        for v in (0..level.points.len()).filter(|&v| !level.held[v]) {
            if evaluated[v].hit == 0 {
                rejected += 1;
            } else {
                level.pre[v] = moved[v];
                level.points[v] = evaluated[v];
            }
        }
    }
    rejected
}

/// A third of the area of M's faces at each vertex of M.
fn vertex_areas(surfaces: &Surfaces) -> Vec<f32> {
    let m = &surfaces.surface;
    let mut areas = vec![0f32; m.len()];
    for t in &surfaces.surface_bvh.faces {
        let (a, b, c) = (
            v3(m[t[0] as usize]),
            v3(m[t[1] as usize]),
            v3(m[t[2] as usize]),
        );
        let third = (b - a).cross(c - a).length() / 6.0;
        for &v in &t[..3] {
            areas[v as usize] += third;
        }
    }
    areas
}

/// The factor of [`WrapOptions::patch_balance`] for each vertex of level `k`: (A / Ā)^γ
/// averaged over its faces, where A is the area of M (`vertex_areas`) whose pre-images lie
/// in the face's base patch (faces 4^k·i … 4^k·(i+1)−1 of level k are patch i).
fn patch_balance(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &Level,
    vertex_areas: &[f32],
    k: u32,
    gamma: f32,
) -> Vec<f32> {
    let patches = level.faces.len() >> (2 * k);
    let mut area = vec![0f32; patches];
    for (m, &f) in locate(kernels, surfaces, level).iter().enumerate() {
        if f != crate::kernels::NO_FACE {
            area[(f as usize) >> (2 * k)] += vertex_areas[m];
        }
    }
    let mean = area.iter().sum::<f32>() / patches as f32;
    if mean <= 0.0 {
        return vec![1.0; level.points.len()];
    }
    let patch_factor: Vec<f32> = area
        .iter()
        .map(|&a| (a.max(1e-6 * mean) / mean).powf(gamma))
        .collect();
    let mut sum = vec![0f32; level.points.len()];
    let mut count = vec![0f32; level.points.len()];
    for (f, t) in level.faces.iter().enumerate() {
        for &v in t {
            sum[v as usize] += patch_factor[f >> (2 * k)];
            count[v as usize] += 1.0;
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(&s, &c)| if c > 0.0 { s / c } else { 1.0 })
        .collect()
}

/// Surface relaxation (Sect. 4): umbrella steps in the tangent plane of S at each vertex, then
/// back onto M. P (along M's normal) gives the new point where it agrees with a walk along M
/// by the same displacement; where P misses or jumps to another sheet, the walk's point is
/// taken. A move that would turn a face of S against M, turn a pre-image triangle over on the
/// sphere, or take a vertex farther than the leash from where the level started is undone.
/// Returns the number of moves that did not take P's answer (the walk's, or staying put).
fn relax_surface(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &mut Level,
    opts: &WrapOptions,
    steps: u32,
) -> usize {
    let n = level.points.len();
    let mut density = Vec::new();
    let mut moved = Vec::new();
    let mut fell_back = 0;
    let anchor = level.positions();
    let leash = opts.surface_leash;
    let tau = opts.fidelity * surfaces.diagonal;
    let mut owner = if opts.fidelity > 0.0 {
        locate_cover(kernels, surfaces, level)
    } else {
        Vec::new()
    };
    let mut err = owner_errors(surfaces, level, &owner);
    // M's normals at the vertices: the rays' directions, kept up to date by every move.
    let mut normals = m_normals(surfaces, &level.points);
    for step in 0..steps {
        let alpha = 0.5 * (1.0 - step as f32 / steps as f32);
        let positions = level.positions();
        let own_normals = level.normals();
        kernels.density(
            &level.topo.ring_offsets,
            &level.topo.ring,
            &positions,
            &mut density,
        );
        let params = RelaxParams {
            vertex_count: n as u32,
            mode: MODE_SURFACE,
            alpha,
            shape: opts.surface_shape,
        };
        kernels.relax(
            &params,
            &level.topo.ring_offsets,
            &level.topo.ring,
            &level.fan,
            &positions,
            &level.pre,
            &density,
            &own_normals,
            &mut moved,
        );
        let disp: Vec<Vec4> = (0..n)
            .map(|v| v4(v3(moved[v]) - v3(positions[v])))
            .collect();
        let walked = kernels.walk(
            &level.points,
            &disp,
            &surfaces.surface_bvh,
            &surfaces.adjacency,
        );
        // A relaxed vertex may move at most half its average edge length along the normal.
        let rays: Vec<ProjectRay> = (0..n)
            .into_par_iter()
            .map(|v| {
                let m = moved[v];
                ProjectRay {
                    origin: [m[0], m[1], m[2], 0.5 * density[v].max(1e-12)],
                    dir: normals[v],
                }
            })
            .collect();
        let hits = kernels.project(&rays, &surfaces.surface_bvh);
        let mut candidate: Vec<SurfacePoint> = (0..n)
            .map(|v| {
                let w = walked[v];
                let h = hits[v];
                let tol = 0.25 * v3(disp[v]).length() + 0.05 * density[v];
                if h.hit == 1 && (pos(&h) - pos(&w)).length() <= tol {
                    h
                } else {
                    fell_back += 1;
                    w
                }
            })
            .collect();
        // Apply the moves one colour class at a time (no two neighbours move together, so
        // each face changes by at most one corner and the check below is exact). A move that
        // would turn a face of S against M or over on the sphere (where it was not so before)
        // is retried at half length, twice, then dropped.
        let mut pending: Vec<bool> = (0..n)
            .map(|v| {
                !level.held[v]
                    && (leash <= 0.0
                        || (pos(&candidate[v]) - v3(anchor[v])).length() <= leash * density[v])
            })
            .collect();
        let mut scale = 1.0f32;
        for attempt in 0..3 {
            if attempt > 0 {
                scale *= 0.5;
                let retry: Vec<usize> = (0..n).filter(|&v| pending[v]).collect();
                if retry.is_empty() {
                    break;
                }
                let from: Vec<SurfacePoint> = retry.iter().map(|&v| level.points[v]).collect();
                let d: Vec<Vec4> = retry.iter().map(|&v| v4(v3(disp[v]) * scale)).collect();
                let again = kernels.walk(&from, &d, &surfaces.surface_bvh, &surfaces.adjacency);
                for (i, &v) in retry.iter().enumerate() {
                    candidate[v] = again[i];
                }
            }
            apply_in_classes(
                surfaces,
                level,
                &candidate,
                &mut pending,
                &mut normals,
                &mut owner,
                &mut err,
                tau,
            );
        }
        fell_back += pending.iter().filter(|&&p| p).count();
    }
    fell_back
}

/// Apply the moves to `candidate` of the vertices still `pending`, one colour class at a time
/// (no two neighbours move together, so each face changes by at most one corner and the checks
/// are exact): a move is taken when every face around the vertex keeps facing the way M does
/// and stays positive on the sphere, and (with `owner` non-empty) it passes the coverage
/// bound `tau`. Taken moves clear `pending` and update `owner` and `err`.
#[allow(clippy::too_many_arguments)]
fn apply_in_classes(
    surfaces: &Surfaces,
    level: &mut Level,
    candidate: &[SurfacePoint],
    pending: &mut [bool],
    normals: &mut [Vec4],
    owner: &mut [u32],
    err: &mut [f32],
    tau: f32,
) {
    // The owners by face, rebuilt only after a class that gave a vertex of M another face.
    let mut owned = None;
    let mut stale = true;
    for class in &level.classes {
        let points = &level.points;
        let pre = &level.pre;
        if stale && !owner.is_empty() {
            owned = Some(by_face(owner, level.faces.len()));
            stale = false;
        }
        let owned = &owned;
        let normals_now = &*normals;
        let ok: Vec<Option<(Reassigned, Vec4)>> = class
            .par_iter()
            .map(|&v| {
                let v = v as usize;
                if !pending[v] {
                    return None;
                }
                let to_pre = surfaces.pre_image(&candidate[v]);
                let to = (&candidate[v], v3(to_pre));
                if !move_keeps_fan::<true>(surfaces, level, v, to, points, pre, normals_now) {
                    return None;
                }
                match owned {
                    Some(owned) => coverage_move(surfaces, level, v, to, owned, err, tau),
                    None => Some(Vec::new()),
                }
                .map(|r| (r, to_pre))
            })
            .collect();
        for (i, &v) in class.iter().enumerate() {
            if let Some((reassigned, to_pre)) = &ok[i] {
                let v = v as usize;
                level.points[v] = candidate[v];
                level.pre[v] = *to_pre;
                normals[v] = v4(surfaces.normal_at(&candidate[v]));
                pending[v] = false;
                for &(m, f, e) in reassigned {
                    stale |= owner[m as usize] != f;
                    owner[m as usize] = f;
                    err[m as usize] = e;
                }
            }
        }
    }
}

/// Vertices of M given to another face of S by a move: (vertex, face, distance to it).
type Reassigned = Vec<(u32, u32, f32)>;

/// For each vertex of M, the face of S whose sphere pre-image holds the vertex's own
/// (`NO_FACE` where none was found).
fn locate(kernels: &dyn Kernels, surfaces: &Surfaces, level: &Level) -> Vec<u32> {
    locate_points(kernels, &surfaces.sphere_bvh.vertices, level)
}

/// The face of S owning each point of the coverage set ([`Surfaces::cover`]).
fn locate_cover(kernels: &dyn Kernels, surfaces: &Surfaces, level: &Level) -> Vec<u32> {
    let count = if level.cover_edges {
        surfaces.cover_sphere.len()
    } else {
        surfaces.surface.len()
    };
    locate_points(kernels, &surfaces.cover_sphere[..count], level)
}

/// The face of S whose sphere pre-image holds each of `sphere` (NO_FACE where none does).
fn locate_points(kernels: &dyn Kernels, sphere: &[Vec4], level: &Level) -> Vec<u32> {
    let bvh = MeshBvh::new(level.pre.clone(), &level.faces);
    let positions = level.positions();
    kernels
        .sphere_eval(sphere, &bvh, &positions)
        .iter()
        .map(|h| {
            if h.hit == 1 {
                h.face
            } else {
                crate::kernels::NO_FACE
            }
        })
        .collect()
}

/// Distance from each point of the coverage set to the flat face of S that owns it (0 where
/// none does).
fn owner_errors(surfaces: &Surfaces, level: &Level, owner: &[u32]) -> Vec<f32> {
    owner
        .par_iter()
        .enumerate()
        .map(|(m, &f)| {
            if f == crate::kernels::NO_FACE {
                return 0.0;
            }
            let t = level.faces[f as usize];
            point_triangle_distance(
                v3(surfaces.cover[m]),
                pos(&level.points[t[0] as usize]),
                pos(&level.points[t[1] as usize]),
                pos(&level.points[t[2] as usize]),
            )
        })
        .collect()
}

/// Euclidean distance from `p` to the triangle (a, b, c) (Ericson, Real-Time Collision
/// Detection, 5.1.5): the f32, distance-only form of `metrics::closest_point_on_triangle`,
/// for the coverage bound's hot loop, which works on the kernels' f32 positions.
#[inline]
fn point_triangle_distance(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (ap - ab * v).length();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (ap - ac * w).length();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (bp - (c - b) * w).length();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (ap - ab * v - ac * w).length()
}

/// The vertices of M owned by each face of S, as CSR (offsets, items).
fn by_face(owner: &[u32], faces: usize) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32; faces + 1];
    for &f in owner {
        if (f as usize) < faces {
            offsets[f as usize + 1] += 1;
        }
    }
    for i in 0..faces {
        offsets[i + 1] += offsets[i];
    }
    let mut fill = offsets.clone();
    let mut items = vec![0u32; offsets[faces] as usize];
    for (m, &f) in owner.iter().enumerate() {
        if (f as usize) < faces {
            items[fill[f as usize] as usize] = m as u32;
            fill[f as usize] += 1;
        }
    }
    (offsets, items)
}

/// Coverage check of moving vertex `v` to `to` (with `to_pre`, its pre-image on the sphere,
/// found once by the caller): the vertices of M owned by the faces around `v` are re-assigned
/// among those faces (their union on the sphere does not change), and the sum of squared
/// excesses over `tau` of their distances to their flat faces of S may not grow (`err` holds
/// the current distances). Returns the re-assignments with their new distances when the move
/// passes.
#[allow(clippy::too_many_arguments)]
fn coverage_move(
    surfaces: &Surfaces,
    level: &Level,
    v: usize,
    (to, to_pre): (&SurfacePoint, Vec3),
    owned: &(Vec<u32>, Vec<u32>),
    err: &[f32],
    tau: f32,
) -> Option<Reassigned> {
    let (lo, hi) = (
        level.topo.ring_offsets[v] as usize,
        level.topo.ring_offsets[v + 1] as usize,
    );
    let owned_by = |k: usize| {
        let f = level.fan_face[k] as usize;
        &owned.1[owned.0[f] as usize..owned.0[f + 1] as usize]
    };
    // On fine levels most fans own no vertex of M: nothing to reassign, nothing to bound.
    if (lo..hi).all(|k| owned_by(k).is_empty()) {
        return Some(Vec::new());
    }
    let sp = &surfaces.cover_sphere;
    let mp = &surfaces.cover;
    let to_pos = pos(to);
    // Only v's corner moves: a face's distance to a point grows by at most this.
    let moved = (to_pos - pos(&level.points[v])).length();
    let excess = |e: f32| (e - tau).max(0.0).powi(2);
    // The edge planes of each fan face (v at `to`) through the centre, once per move: the
    // loop below tests every vertex of M the fan owns against them.
    let planes: Vec<[Vec3; 3]> = level.fan[lo..hi]
        .iter()
        .map(|&[a, b]| {
            let (sa, sb) = (v3(level.pre[a as usize]), v3(level.pre[b as usize]));
            [to_pre.cross(sa), sa.cross(sb), sb.cross(to_pre)]
        })
        .collect();
    // How far inside fan face j the sphere point s is (negative: outside).
    let inside = |j: usize, s: Vec3| {
        let [p, q, r] = &planes[j - lo];
        p.dot(s).min(q.dot(s)).min(r.dot(s))
    };
    // With every fan face positive on the sphere they do not overlap, and a point inside one
    // is outside the others: the face it is inside of is the best-scoring one.
    let clean = (lo..hi).all(|j| {
        let [a, b] = level.fan[j];
        let (sa, sb) = (v3(level.pre[a as usize]), v3(level.pre[b as usize]));
        sphere_orientation(to_pre, sa, sb) > 0.0
    });
    let mut old_err = 0.0f32;
    let mut new_err = 0.0f32;
    let mut out = Vec::new();
    for k in lo..hi {
        for &m in owned_by(k) {
            let e0 = err[m as usize];
            old_err += excess(e0);
            let pm = v3(mp[m as usize]);
            let sm = v3(sp[m as usize]);
            // New owner: the fan face holding its pre-image with v at `to`; most stay in
            // their own face, so it is tried first.
            let best = if clean && inside(k, sm) > 0.0 {
                k
            } else {
                let mut best = (f32::NEG_INFINITY, lo);
                for j in lo..hi {
                    let score = inside(j, sm);
                    if score > best.0 {
                        best = (score, j);
                    }
                }
                best.1
            };
            // `err` may hold an upper bound of the distance where that bound is within tau
            // (the excess is then exactly zero either way); the bound grows by `moved`.
            let bound = (e0 + moved) * (1.0 + 1e-5);
            let e1 = if best == k && bound <= tau {
                bound
            } else {
                let [a, b] = level.fan[best];
                point_triangle_distance(
                    pm,
                    to_pos,
                    pos(&level.points[a as usize]),
                    pos(&level.points[b as usize]),
                )
            };
            new_err += excess(e1);
            out.push((m, level.fan_face[best], e1));
        }
    }
    (new_err <= old_err).then_some(out)
}

/// M's normal at each vertex of a level, as `move_keeps_fan` reads it; whoever moves a vertex
/// updates its entry.
fn m_normals(surfaces: &Surfaces, points: &[SurfacePoint]) -> Vec<Vec4> {
    points
        .par_iter()
        .map(|p| v4(surfaces.normal_at(p)))
        .collect()
}

/// Whether moving vertex `v` to `to` (pre-image `s_to`) keeps every face around it facing the
/// way M does and positively oriented on the sphere, where it was so before. With `FACING`
/// false only the sphere half is checked: the snap (`snap`), where M's normal is no guide at
/// a corner.
/// `normals` holds M's normal at each of `points` ([`m_normals`]; unread when `FACING` is
/// false), so that a ring vertex's normal is not found again for every move beside it.
fn move_keeps_fan<const FACING: bool>(
    surfaces: &Surfaces,
    level: &Level,
    v: usize,
    (to, s_to): (&SurfacePoint, Vec3),
    points: &[SurfacePoint],
    pre: &[Vec4],
    normals: &[Vec4],
) -> bool {
    let (lo, hi) = (
        level.topo.ring_offsets[v] as usize,
        level.topo.ring_offsets[v + 1] as usize,
    );
    let from = &points[v];
    let s_from = v3(pre[v]);
    let ends = FACING.then(|| (v3(normals[v]), surfaces.normal_at(to)));
    level.fan[lo..hi].iter().all(|&[a, b]| {
        let (pa, pb) = (&points[a as usize], &points[b as usize]);
        let faces_m = ends.is_none_or(|(n_from, n_to)| {
            let m = v3(normals[a as usize]) + v3(normals[b as usize]);
            let facing =
                |p: &SurfacePoint, n: Vec3| (pos(pa) - pos(p)).cross(pos(pb) - pos(p)).dot(m + n);
            facing(to, n_to) > 0.0 || facing(from, n_from) <= 0.0
        });
        let (sa, sb) = (v3(pre[a as usize]), v3(pre[b as usize]));
        let orient = |s: Vec3| sphere_orientation(s, sa, sb);
        faces_m && (orient(s_to) > 0.0 || orient(s_from) <= 0.0)
    })
}

/// Energy of a face of a vertex's fan that is turned over in its tangent plane (see
/// [`vertex_energy`]); above any shape energy of faces that are not.
const TANGLE: f32 = 1e20;

/// The farthest a move of [`optimize_sphere`] or a snap ([`snap`]) may take a vertex on M, in
/// mean lengths of its edges. The repair's candidates are short steps on the sphere, but
/// where F compresses a part of M into a small region of the sphere, a short step can land
/// far away on M, and the vertex's faces then bridge M: on scorpion_low_resolution.obj
/// (odedstein/meshes) at level 5, one vertex of the finest level's repair jumped 0.46 where
/// its edges were 0.06 long, and S5's faces there were 1.38% of the diagonal from the input,
/// over the goal (0.82% with the limit). All such jumps there were untangling moves (see
/// [`MoveRules::fix_folds`]). A snap moves a corner of the face of S that owns an uncovered
/// vertex of M onto it, and that face can lie across a gap of M: on the coil of the stress
/// shapes one corner went 0.55 where its edges were 0.035 long, across the gap between two
/// turns (1.33% → 0.76% with the limit). A limit of 1 took the coil from 1.33% to 1.60%
/// (repair only); with 2, of the test meshes only knight and scorpion change, and little
/// (knight's faces under 5° 553 → 545; scorpion's Hausdorff 0.77% → 0.76%).
const MAX_JUMP: f32 = 2.0;

/// Folded edges (unit normals at dot < -1/2) among the edges of the faces around vertex `v`
/// when it sits at `p`: its own edges and the far edges of its fan.
fn local_folds(
    v: usize,
    p: Vec3,
    topo: &Topology,
    fan: &[[u32; 2]],
    points: &[SurfacePoint],
) -> usize {
    FoldCheck::new(v, topo, fan, points).count(p, points)
}

/// [`local_folds`] of one vertex at many trial positions: what does not move with the vertex
/// is found once. Fan slot `i` is the face (v, x, y) of `fan[i] = [x, y]`; across its edge
/// v–y lies the slot `next[i]` (the fan face (v, y, z)), and across x–y the face (y, x, w) of
/// x's fan, whose normal `far[i]` does not involve v.
struct FoldCheck<'a> {
    own: &'a [[u32; 2]],
    next: Vec<Option<usize>>,
    far: Vec<Option<Vec3>>,
}

impl<'a> FoldCheck<'a> {
    fn new(v: usize, topo: &Topology, fan: &'a [[u32; 2]], points: &[SurfacePoint]) -> Self {
        let slots = |j: u32| {
            &fan[topo.ring_offsets[j as usize] as usize..topo.ring_offsets[j as usize + 1] as usize]
        };
        let own = slots(v as u32);
        let at = |j: u32| pos(&points[j as usize]);
        let next = own
            .iter()
            .map(|&[_, y]| own.iter().position(|f| f[0] == y))
            .collect();
        // The face (y, x, w) is (x, w, y) in x's fan.
        let far = own
            .iter()
            .map(|&[x, y]| {
                slots(x)
                    .iter()
                    .find(|f| f[1] == y && f[0] as usize != v)
                    .map(|&[w, _]| (at(x) - at(y)).cross(at(w) - at(y)).normalize_or_zero())
            })
            .collect();
        FoldCheck { own, next, far }
    }

    /// The folded edges with the vertex at `p`.
    fn count(&self, p: Vec3, points: &[SurfacePoint]) -> usize {
        let at = |j: u32| pos(&points[j as usize]);
        let normal = |[x, y]: [u32; 2]| (at(x) - p).cross(at(y) - p).normalize_or_zero();
        let mut folds = 0;
        for (i, &slot) in self.own.iter().enumerate() {
            let nf = normal(slot);
            if let Some(j) = self.next[i]
                && nf.dot(normal(self.own[j])) < -0.5
            {
                folds += 1;
            }
            if let Some(nw) = self.far[i]
                && nf.dot(nw) < -0.5
            {
                folds += 1;
            }
        }
        folds
    }
}

/// How far a move may take a vertex at `p` with `ring` on M: [`MAX_JUMP`] times the mean
/// length of its edges.
fn reach(p: Vec3, ring: &[u32], points: &[SurfacePoint]) -> f32 {
    MAX_JUMP
        * (ring
            .iter()
            .map(|&j| (pos(&points[j as usize]) - p).length())
            .sum::<f32>()
            / ring.len().max(1) as f32)
}

/// Longest edge from a vertex at `p` to its ring.
fn longest_edge(p: Vec3, ring: &[u32], points: &[SurfacePoint]) -> f32 {
    ring.iter()
        .map(|&j| (pos(&points[j as usize]) - p).length())
        .fold(0.0, f32::max)
}

/// Shape quality of the faces around a vertex at `p`, measured in the plane normal to `n`
/// (the normal of S at the vertex, held fixed while candidates are compared), plus a size
/// term pulling its edges towards `target` length. Measuring in the tangent plane matters:
/// in 3D, the faces around the tip of a protrusion grow more regular as the tip is pulled
/// down, and the optimisation would shave protrusions off. A face turned over in that plane
/// costs [`TANGLE`] times one plus its negative area over its squared edge lengths: no move
/// turns a face of an untangled fan over, and a fan already tangled (folds left by the split
/// of an earlier level) can untangle step by step, which an infinite energy blocked.
/// Measured at level 5, with the repair on the finest level only: folded edges armadillo
/// 450 → 301, knight 501 → 435.
fn vertex_energy(
    p: Vec3,
    n: Vec3,
    fan: &[[u32; 2]],
    ring: &[u32],
    points: &[SurfacePoint],
    target: f32,
) -> f32 {
    const INV_4_SQRT3: f32 = 0.144_337_57;
    let flat = |d: Vec3| d - n * n.dot(d);
    let mut e = 0.0f32;
    for &[x, y] in fan {
        let (a, b) = (
            flat(pos(&points[x as usize]) - p),
            flat(pos(&points[y as usize]) - p),
        );
        let area2 = a.cross(b).dot(n);
        let sum2 = a.length_squared() + (b - a).length_squared() + b.length_squared();
        if area2 <= 0.0 {
            // Turned over: a penalty above any shape energy, smaller the less it is turned.
            e += TANGLE * (1.0 - area2 / sum2.max(f32::MIN_POSITIVE));
            continue;
        }
        // 1 for an equilateral triangle, growing without bound as it degenerates.
        e += sum2 * INV_4_SQRT3 / (0.5 * area2);
    }
    if target > 0.0 {
        for &j in ring {
            let r = flat(pos(&points[j as usize]) - p).length() / target - 1.0;
            e += 0.5 * r * r;
        }
    }
    e
}

/// Greedy colouring: no two neighbours share a colour. Returns the vertices of each colour.
fn colour_classes(topo: &Topology, n: usize) -> Vec<Vec<u32>> {
    let mut colour = vec![u32::MAX; n];
    let mut classes: Vec<Vec<u32>> = Vec::new();
    for v in 0..n {
        let mut used = 0u64;
        for &j in topo.neighbours(v) {
            let c = colour[j as usize];
            if c < 64 {
                used |= 1 << c;
            }
        }
        let c = (!used).trailing_zeros().min(63);
        colour[v] = c;
        if classes.len() <= c as usize {
            classes.resize(c as usize + 1, Vec::new());
        }
        classes[c as usize].push(v as u32);
    }
    classes
}

/// What [`optimize_sphere`] weighs and checks besides shape.
#[derive(Clone, Copy)]
struct MoveRules {
    /// Weight of the tether to where the sweeps found each vertex (`repair_tether`).
    tether: f32,
    /// The coverage bound (absolute), with the fan checks; `None` moves unchecked.
    fidelity: Option<f32>,
    /// Take moves that remove a folded edge even when they cost shape.
    fix_folds: bool,
}

/// Shape optimisation in the sphere domain (our addition to Sect. 7): each vertex tries a few
/// moves of its pre-image — six directions and the weighted umbrella target — evaluates them
/// through F, and keeps the one that most improves the shape of its faces on M. Colour classes
/// are processed in turn (Jacobi inside a class, so it maps to one dispatch per class), and
/// a vertex's step shrinks when nothing improves. Moves are exact points of M, at most
/// [`MAX_JUMP`] mean edge lengths from where the vertex was; they do not turn a face over in
/// the tangent plane (see [`vertex_energy`]) or add a folded edge ([`local_folds`]), and with
/// `fix_folds` a move that removes a folded edge is taken even when it costs shape. Returns
/// the number of accepted moves.
fn optimize_sphere(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &mut Level,
    sweeps: u32,
    only: Option<&[bool]>,
    rules: MoveRules,
) -> usize {
    let MoveRules {
        tether,
        fidelity,
        fix_folds,
    } = rules;
    if sweeps == 0 {
        return 0;
    }
    let mut owner = match fidelity {
        Some(_) => locate_cover(kernels, surfaces, level),
        None => Vec::new(),
    };
    let mut err = owner_errors(surfaces, level, &owner);
    let mut normals = match fidelity {
        Some(_) => m_normals(surfaces, &level.points),
        None => Vec::new(),
    };
    let n = level.points.len();
    let mut classes = level.classes.clone();
    for c in classes.iter_mut() {
        c.retain(|&v| !level.held[v as usize]);
    }
    if let Some(mask) = only {
        for c in classes.iter_mut() {
            c.retain(|&v| mask[v as usize]);
        }
        classes.retain(|c| !c.is_empty());
    }
    let start: Vec<Vec3> = level.points.iter().map(pos).collect();
    let mut step: Vec<f32> = (0..n)
        .map(|v| {
            let ring = level.topo.neighbours(v);
            let s = ring
                .iter()
                .map(|&j| (v3(level.pre[j as usize]) - v3(level.pre[v])).length())
                .sum::<f32>();
            0.25 * s / ring.len().max(1) as f32
        })
        .collect();
    let mut density = Vec::new();
    let mut accepted = 0;
    const DIRS: usize = 6;
    for sweep in 0..sweeps {
        kernels.density(
            &level.topo.ring_offsets,
            &level.topo.ring,
            &level.positions(),
            &mut density,
        );
        let own = level.normals();
        // The owners by face, rebuilt only after a class that gave a vertex of M another face.
        let mut owned = None;
        let mut stale = true;
        for class in &classes {
            if stale && fidelity.is_some() {
                owned = Some(by_face(&owner, level.faces.len()));
                stale = false;
            }
            // Candidates: DIRS directions in the sphere's tangent plane, and the umbrella target.
            let queries: Vec<Vec4> = class
                .par_iter()
                .flat_map_iter(|&v| {
                    let v = v as usize;
                    let s = v3(level.pre[v]);
                    let helper = if s.x.abs() < 0.6 { Vec3::X } else { Vec3::Y };
                    let e1 = s.cross(helper).normalize();
                    let e2 = s.cross(e1);
                    let mut c = Vec3::ZERO;
                    let mut w = 0.0;
                    for &j in level.topo.neighbours(v) {
                        c += v3(level.pre[j as usize]) * density[j as usize];
                        w += density[j as usize];
                    }
                    let umbrella = if w > 0.0 {
                        (s + 0.5 * (c / w - s)).normalize()
                    } else {
                        s
                    };
                    let h = step[v];
                    let turn = sweep as f32 * 0.5;
                    // The candidates lie near the vertex: its face of M' is the hint.
                    let face = level.points[v].face;
                    (0..DIRS)
                        .map(move |k| {
                            let a = turn + k as f32 * std::f32::consts::TAU / DIRS as f32;
                            hinted((s + (e1 * a.cos() + e2 * a.sin()) * h).normalize(), face)
                        })
                        .chain(std::iter::once(hinted(umbrella, face)))
                })
                .collect();
            let evals = kernels.sphere_eval(&queries, &surfaces.sphere_bvh, &surfaces.surface);
            let points = &level.points;
            let start = &start;
            let topo = &level.topo;
            let fan = &level.fan;
            let density = &density;
            let own = &own;
            let owned = &owned;
            let err_ref = &err;
            let normals_now = &normals;
            let lvl = &*level;
            let decisions: Vec<Option<(usize, Reassigned)>> = class
                .par_iter()
                .enumerate()
                .map(|(i, &v)| {
                    let v = v as usize;
                    let (lo, hi) = (
                        topo.ring_offsets[v] as usize,
                        topo.ring_offsets[v + 1] as usize,
                    );
                    let ring = &topo.ring[lo..hi];
                    let target = ring.iter().map(|&j| density[j as usize]).sum::<f32>()
                        / ring.len().max(1) as f32;
                    let here = &points[v];
                    let n = v3(own[v]);
                    let tie =
                        |p: Vec3| tether * ((p - start[v]).length() / target.max(1e-30)).powi(2);
                    let e0 = vertex_energy(pos(here), n, &fan[lo..hi], ring, points, target)
                        + tie(pos(here));
                    let check = FoldCheck::new(v, topo, fan, points);
                    let folds0 = check.count(pos(here), points);
                    let longest0 = (e0 >= TANGLE).then(|| longest_edge(pos(here), ring, points));
                    let reach = reach(pos(here), ring, points);
                    // A candidate is taken if it lowers the energy without adding a folded
                    // edge, or (on the finest level) if it removes one without turning a face
                    // over; fewer folds first, then lower energy. Untangling may not stretch
                    // the fan: a longer edge can bridge a gap of M across which no vertex of M
                    // is owned (scorpion, level 5: Hausdorff 0.90% → 1.55% without this).
                    let mut better: Vec<(usize, f32, usize)> = (0..=DIRS)
                        .filter_map(|k| {
                            let c = &evals[i * (DIRS + 1) + k];
                            if c.hit == 0 || (pos(c) - pos(here)).length() > reach {
                                return None;
                            }
                            let e = vertex_energy(pos(c), n, &fan[lo..hi], ring, points, target)
                                + tie(pos(c));
                            // Folds are counted only where the candidate could be taken.
                            let lower = e < e0 * (1.0 - 1e-4);
                            let may_unfold = fix_folds && folds0 > 0;
                            if !(lower || may_unfold) {
                                return None;
                            }
                            let f = check.count(pos(c), points);
                            let stretches =
                                longest0.is_some_and(|l| longest_edge(pos(c), ring, points) > l);
                            let improves = lower && f <= folds0 && !stretches;
                            let unfolds = fix_folds && f < folds0 && (e < TANGLE || e < e0);
                            (improves || unfolds).then_some((f, e, k))
                        })
                        .collect();
                    better.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
                    better.into_iter().find_map(|(_, _, k)| {
                        let c = &evals[i * (DIRS + 1) + k];
                        match (fidelity, owned) {
                            (Some(tau), Some(owned)) => {
                                let to = (c, v3(surfaces.pre_image(c)));
                                if !move_keeps_fan::<true>(
                                    surfaces,
                                    lvl,
                                    v,
                                    to,
                                    points,
                                    &lvl.pre,
                                    normals_now,
                                ) {
                                    return None;
                                }
                                coverage_move(surfaces, lvl, v, to, owned, err_ref, tau)
                                    .map(|r| (k, r))
                            }
                            _ => Some((k, Vec::new())),
                        }
                    })
                })
                .collect();
            for (i, &v) in class.iter().enumerate() {
                let v = v as usize;
                match &decisions[i] {
                    Some((k, reassigned)) => {
                        level.pre[v] = v4(v3(queries[i * (DIRS + 1) + k]));
                        level.points[v] = evals[i * (DIRS + 1) + k];
                        if !normals.is_empty() {
                            normals[v] = v4(surfaces.normal_at(&level.points[v]));
                        }
                        for &(m, f, e) in reassigned {
                            stale |= owner[m as usize] != f;
                            owner[m as usize] = f;
                            err[m as usize] = e;
                        }
                        accepted += 1;
                    }
                    None => step[v] *= 0.5,
                }
            }
        }
    }
    accepted
}

/// Vertices near trouble: corners of faces with an angle under `min_deg` or beside an edge
/// whose faces fold (normals at dot < 0), and their 1-rings.
fn repair_mask(level: &Level, min_deg: f32) -> Vec<bool> {
    let n = level.points.len();
    let cos_max = min_deg.to_radians().cos();
    let normals: Vec<Vec3> = level
        .faces
        .iter()
        .map(|f| {
            let (a, b, c) = (
                pos(&level.points[f[0] as usize]),
                pos(&level.points[f[1] as usize]),
                pos(&level.points[f[2] as usize]),
            );
            (b - a).cross(c - a).normalize_or_zero()
        })
        .collect();
    let mut bad = vec![false; n];
    for f in &level.faces {
        let p = [
            pos(&level.points[f[0] as usize]),
            pos(&level.points[f[1] as usize]),
            pos(&level.points[f[2] as usize]),
        ];
        let sharp = (0..3).any(|k| {
            let (u, w) = (
                (p[(k + 1) % 3] - p[k]).normalize_or_zero(),
                (p[(k + 2) % 3] - p[k]).normalize_or_zero(),
            );
            u.dot(w) > cos_max
        });
        if sharp {
            for &v in f {
                bad[v as usize] = true;
            }
        }
    }
    // Folded edges: faces sharing an edge with opposed normals.
    let mut by_edge = std::collections::HashMap::with_capacity(level.faces.len() * 3);
    for (fi, f) in level.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if let Some(&g) = by_edge.get(&(b, a)) {
                if normals[fi].dot(normals[g]) < 0.0 {
                    bad[a as usize] = true;
                    bad[b as usize] = true;
                }
            } else {
                by_edge.insert((a, b), fi);
            }
        }
    }
    let mut out = bad.clone();
    for (v, _) in bad.iter().enumerate().filter(|(_, b)| **b) {
        for &j in level.topo.neighbours(v) {
            out[j as usize] = true;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::{CpuKernels, NO_FACE};
    use crate::shapes::icosphere;
    use glam::DQuat;

    /// M: a unit sphere with a cone of `height` over the cap of angle `cap` about +z, with the
    /// radial sphere map, so that the cone's whole side lies in that small cap of the sphere.
    /// S: an icosphere with `subdivisions`, turned, its vertices placed on M through F.
    fn cone_and_level(cap: f64, height: f64, subdivisions: u32) -> (Surfaces, Level) {
        let sphere = icosphere(5);
        let lift = |s: DVec3| 1.0 + height * (1.0 - s.z.clamp(-1.0, 1.0).acos() / cap).max(0.0);
        let m = TriMesh::new(
            sphere.positions.iter().map(|&s| s * lift(s)).collect(),
            sphere.faces.clone(),
        );
        let surfaces = Surfaces::new(&m, &sphere.positions);
        let s = icosphere(subdivisions);
        let turn =
            DQuat::from_rotation_arc(s.positions[0], DVec3::new(0.31, 0.17, 0.93).normalize());
        let pre: Vec<Vec4> = s
            .positions
            .iter()
            .map(|&p| v4((turn * p).as_vec3()))
            .collect();
        let points = eval(&surfaces, &pre);
        (surfaces, Level::new(s.faces.clone(), points, pre))
    }

    /// F at the sphere points `pre`: their points on M.
    fn eval(surfaces: &Surfaces, pre: &[Vec4]) -> Vec<SurfacePoint> {
        let queries: Vec<Vec4> = pre.iter().map(|&p| hinted(v3(p), NO_FACE)).collect();
        CpuKernels.sphere_eval(&queries, &surfaces.sphere_bvh, &surfaces.surface)
    }

    /// Untangling a fan on a part of M that F compresses: each vertex of S in turn is pulled
    /// across each of its neighbours on the sphere, and one sweep of the repair on that vertex
    /// alone must untangle it without taking it farther than [`MAX_JUMP`] mean edge lengths.
    /// Without the limit, moves on the narrowest cone went up to 5.4 mean edge lengths.
    #[test]
    fn untangling_does_not_jump_along_a_compressed_part_of_m() {
        for (cap, height, subdivisions) in [(0.15, 20.0, 3), (0.3, 12.0, 2)] {
            let (surfaces, level) = cone_and_level(cap, height, subdivisions);
            let n = level.points.len();
            let (mut tangled, mut untangled) = (0, 0);
            for v in 0..n {
                for &j in level.topo.neighbours(v) {
                    let (sv, sj) = (v3(level.pre[v]), v3(level.pre[j as usize]));
                    let mut pre = level.pre.clone();
                    pre[v] = v4((sj + 0.3 * (sj - sv)).normalize());
                    let mut points = level.points.clone();
                    points[v] = eval(&surfaces, &pre[v..=v])[0];
                    let mut one = Level::new(level.faces.clone(), points, pre);
                    let ring = one.topo.neighbours(v);
                    let here = pos(&one.points[v]);
                    let mean = ring
                        .iter()
                        .map(|&j| (pos(&one.points[j as usize]) - here).length())
                        .sum::<f32>()
                        / ring.len() as f32;
                    let folds = |one: &Level| {
                        FoldCheck::new(v, &one.topo, &one.fan, &one.points)
                            .count(pos(&one.points[v]), &one.points)
                    };
                    let before = folds(&one);
                    if before == 0 {
                        continue;
                    }
                    tangled += 1;
                    let only: Vec<bool> = (0..n).map(|u| u == v).collect();
                    let rules = MoveRules {
                        tether: 0.0,
                        fidelity: None,
                        fix_folds: true,
                    };
                    optimize_sphere(&CpuKernels, &surfaces, &mut one, 1, Some(&only), rules);
                    let jump = (pos(&one.points[v]) - here).length() / mean;
                    assert!(
                        jump <= MAX_JUMP,
                        "cone {cap} rad, height {height}: vertex {v} pulled across {j} moved {jump:.2} mean edge lengths"
                    );
                    untangled += usize::from(folds(&one) < before);
                }
            }
            eprintln!(
                "cone {cap} rad, height {height}: {untangled} of {tangled} tangled fans untangled"
            );
            assert!(tangled >= 3 * n, "{tangled} of {n}");
            assert!(untangled * 100 >= tangled * 95, "{untangled} of {tangled}");
        }
    }

    /// Patch balancing on M = a sphere with a tall cone that F compresses into a small cap,
    /// each face of an icosphere its own patch (level 0): the faces over the cap hold far more
    /// of M than the others, and the balanced weights move them apart until the areas of M
    /// the faces hold vary much less than under the weights of eq. (1) alone.
    #[test]
    fn patch_balancing_evens_out_the_area_of_m_the_patches_hold() {
        let (surfaces, start) = cone_and_level(0.3, 12.0, 2);
        let areas = vertex_areas(&surfaces);
        let total: f32 = areas.iter().sum();
        let cv = |level: &Level| {
            let mut held = vec![0f64; level.faces.len()];
            let mut found = 0f32;
            for (m, &f) in locate(&CpuKernels, &surfaces, level).iter().enumerate() {
                if f != NO_FACE {
                    held[f as usize] += f64::from(areas[m]);
                    found += areas[m];
                }
            }
            assert!(found > 0.99 * total, "{found} of {total} located");
            crate::metrics::coefficient_of_variation(&held)
        };
        let relaxed = |balance: Option<(u32, f32)>| {
            let mut level =
                Level::new(start.faces.clone(), start.points.clone(), start.pre.clone());
            relax_sphere(&CpuKernels, &surfaces, &mut level, 48, 0.0, balance);
            level
        };
        let (before, plain, balanced) =
            (cv(&start), cv(&relaxed(None)), cv(&relaxed(Some((0, 1.0)))));
        eprintln!(
            "CV of the area of M held per face: start {before:.3}, eq. (1) {plain:.3}, balanced {balanced:.3}"
        );
        assert!(
            balanced < 0.7 * plain,
            "balanced {balanced:.3}, eq. (1) {plain:.3}"
        );
    }
}
