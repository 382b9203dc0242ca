//! The base mesh S0 (paper Sect. 6).
//!
//! Start from an icosahedron C on the unit sphere. Every triangle t of M' goes to the cell
//! (face of C) containing the central projection of its centroid; a cell's area is the summed
//! area of the ORIGINAL triangles of M in it. Then alternate: density-weighted umbrella
//! relaxation of C's vertices on the sphere (a vertex's density is the summed area of its
//! cells), re-projecting and re-assigning after every step; and, while the cell areas still vary
//! too much, split the edges whose two cells have the largest summed area (bisecting both).
//! S0 = F(C).
//!
//! Departures from the paper: a mesh with fewer than [`COARSE_FACES`] faces is sampled on
//! sub-triangles of its faces for the cell areas (one sample per face cannot give equal cells
//! on a coarse mesh); several non-adjacent edges are split per round (the paper splits
//! one), a relaxation step that would flip a cell of C on the sphere is undone for the
//! vertices involved, so C stays a valid spherical triangulation, and after each relaxation
//! C's edges are flipped towards a Delaunay triangulation of its vertices' points on M (the
//! relaxation equalises areas, not shapes; see [`BaseOptions::flip_rounds`]).

use crate::mesh::Topology;
use crate::{TriMesh, metrics::coefficient_of_variation};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};

/// How the base mesh is grown.
#[derive(Clone, Debug)]
pub struct BaseOptions {
    /// Exact target face count (grown by splits until reached). `None`: stop when the cell
    /// areas are near equal (`cv_target`) or `max_faces` is reached.
    pub target_faces: Option<usize>,
    /// Coefficient of variation of the cell areas that counts as "near equal". Default 0.1.
    pub cv_target: f64,
    /// Upper bound on the face count when no target is given. Default 128.
    pub max_faces: usize,
    /// Smallest fraction of M's area that S0's flat triangles must cover. Default 0.7.
    pub min_cover: f64,
    /// Rounds of Delaunay edge flips (on S0's points on M) after each relaxation; 0 = none.
    /// Equal-area relaxation on an anisotropic sphere map leaves long thin base triangles,
    /// and every level inherits their shape. Measured at level 5, 0 → 4 rounds: spot
    /// 1st-percentile angle 13.2° → 19.5°, fandisk 27.2° → 32.6°, hammer patch-area CV
    /// 0.51 → 0.29, scorpion Hausdorff 1.07% → 0.80%; horse is the exception (faces under 5°
    /// 295 → 796). Default 4.
    pub flip_rounds: usize,
    /// How S0 is chosen ([`BaseStrategy`]). Default [`BaseStrategy::Auto`].
    pub strategy: BaseStrategy,
}

/// Which base mesh to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BaseStrategy {
    /// The paper's: grown from the icosahedron by relaxation and splits ([`build`]).
    Grow,
    /// Farthest-point samples of M joined on the sphere ([`build_sampled`]); without a
    /// target, [`SAMPLED_FACES`] faces.
    Sample,
    /// Both: the grown base and a sampled one (of the target size if one is given, else of
    /// the grown one's size but at least [`SAMPLED_FACES`]), each shrink-wrapped to a probe
    /// level; the one meeting more of the fidelity goals, then the better-shaped, is kept,
    /// unless it is farther from M than the grown one (`remesh::choose_base`).
    #[default]
    Auto,
}

impl BaseStrategy {
    /// The name used on the command line (`--base NAME`) and in reports.
    pub fn name(self) -> &'static str {
        match self {
            BaseStrategy::Grow => "grow",
            BaseStrategy::Sample => "sample",
            BaseStrategy::Auto => "auto",
        }
    }

    /// How a base built this way is named in messages: "grown" or "sampled" (`Auto` is a
    /// choice between the two, never how a base was built).
    pub fn built(self) -> &'static str {
        match self {
            BaseStrategy::Grow => "grown",
            BaseStrategy::Sample => "sampled",
            BaseStrategy::Auto => "grown or sampled",
        }
    }
}

/// Face count of a sampled base when no target is given (38 vertices; the paper reports
/// bases of 20 to 72 faces).
pub const SAMPLED_FACES: usize = 72;

impl Default for BaseOptions {
    fn default() -> Self {
        Self {
            target_faces: None,
            cv_target: 0.1,
            max_faces: 128,
            min_cover: 0.7,
            flip_rounds: 4,
            strategy: BaseStrategy::Auto,
        }
    }
}

/// The base mesh on the sphere, before evaluation through F.
#[derive(Clone, Debug)]
pub struct BaseMesh {
    /// Vertices of C on the unit sphere.
    pub sphere: Vec<DVec3>,
    pub faces: Vec<[u32; 3]>,
    /// Coefficient of variation of the cell areas (areas measured on M).
    pub cell_area_cv: f64,
    pub splits: usize,
    pub relax_steps: usize,
    /// Where the growth with Delaunay flips missed `cv_target` at `max_faces` and the base
    /// was grown again without them ([`build`]): the face count and cell-area CV the growth
    /// with flips ended at.
    pub flipped: Option<(usize, f64)>,
}

/// The regular icosahedron on the unit sphere, faces counter-clockwise seen from outside.
pub fn icosahedron() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let m = crate::shapes::icosahedron();
    (m.positions, m.faces)
}

#[inline]
fn det(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    a.dot(b.cross(c))
}

/// Whether the spherical triangle (a, b, c) is positively oriented about the centre, with the
/// margin both edge flips of a base use.
#[inline]
fn positive_on_sphere(a: DVec3, b: DVec3, c: DVec3) -> bool {
    (b - a).cross(c - a).dot(a + b + c) > 1e-12
}

/// The edge from corner `k` of face `f` = (a, b, c) to the next, if a flip may replace it:
/// the face across it, g = (b, a, d), exists, neither a nor b would drop below three edges,
/// and c–d is not an edge already. Returns g and the quad [a, b, c, d].
fn flip_candidate(
    faces: &[[u32; 3]],
    by_edge: &HashMap<(u32, u32), usize>,
    valence: &[usize],
    f: usize,
    k: usize,
) -> Option<(usize, [u32; 4])> {
    let t = faces[f];
    let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
    let &g = by_edge.get(&(b, a))?;
    if valence[a as usize] <= 3 || valence[b as usize] <= 3 {
        return None;
    }
    let u = faces[g];
    let d = u[(u.iter().position(|&x| x == b).unwrap_or(0) + 2) % 3];
    if by_edge.contains_key(&(c, d)) || by_edge.contains_key(&(d, c)) {
        return None;
    }
    Some((g, [a, b, c, d]))
}

/// Face adjacency: `adj[f][k]` is the face across the edge (corner k, corner k+1) of f.
fn face_adjacency(faces: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut by_edge = HashMap::with_capacity(faces.len() * 3);
    for (f, face) in faces.iter().enumerate() {
        for k in 0..3 {
            by_edge.insert((face[k], face[(k + 1) % 3]), f as u32);
        }
    }
    faces
        .iter()
        .map(|face| {
            let mut a = [u32::MAX; 3];
            for k in 0..3 {
                a[k] = by_edge
                    .get(&(face[(k + 1) % 3], face[k]))
                    .copied()
                    .unwrap_or(u32::MAX);
            }
            a
        })
        .collect()
}

/// The planes through the centre and each edge of each face: `sides[f][k]` = a × b for the
/// edge a → b from corner k, so that `det(q, a, b)` = `q · sides[f][k]`, the same bits.
fn edge_planes(pts: &[DVec3], faces: &[[u32; 3]]) -> Vec<[DVec3; 3]> {
    faces
        .iter()
        .map(|face| {
            std::array::from_fn(|k| pts[face[k] as usize].cross(pts[face[(k + 1) % 3] as usize]))
        })
        .collect()
}

/// Locate q in a spherical triangulation (its faces' [`edge_planes`] and adjacency) by walking
/// from `start`; brute force if the walk does not settle (it can cycle on non-Delaunay
/// triangulations).
fn locate(q: DVec3, start: u32, sides: &[[DVec3; 3]], adj: &[[u32; 3]]) -> u32 {
    let mut f = start as usize;
    'walk: for _ in 0..4 * sides.len() + 8 {
        let mut worst = 0.0;
        let mut next = usize::MAX;
        for (k, &side) in sides[f].iter().enumerate() {
            let d = q.dot(side);
            if d < worst {
                worst = d;
                next = k;
            }
        }
        if next == usize::MAX {
            return f as u32;
        }
        let n = adj[f][next];
        if n == u32::MAX {
            break 'walk;
        }
        f = n as usize;
    }
    // Fallback: the face with the best (largest) minimum edge determinant.
    (0..sides.len())
        .max_by(|&a, &b| {
            let s = |f: usize| {
                sides[f]
                    .iter()
                    .map(|&n| q.dot(n))
                    .fold(f64::INFINITY, f64::min)
            };
            s(a).total_cmp(&s(b))
        })
        .unwrap_or(0) as u32
}

struct Cells {
    /// Sample directions on the sphere: the central projection of the centroid of each
    /// triangle of M', or of each of its k² sub-triangles when M has few faces.
    dirs: Vec<DVec3>,
    /// Area on M of each sample's (sub-)triangle.
    weights: Vec<f64>,
    cell: Vec<u32>,
}

/// A mesh with fewer faces than this is sampled on sub-triangles of its faces for the cell
/// areas: with one sample per face, a mesh of a few faces cannot have equal cells (a 12-face
/// cube grew a 128-face base with a cell-area CV of 0.6).
pub const COARSE_FACES: usize = 2_000;

/// The number of samples a coarse mesh (under [`COARSE_FACES`] faces) gets, at least.
/// Sampling finer meshes too was tried and dropped: at 20,000 samples the 17,152-face demo
/// shape's grown base relaxed into very unequal cells after its first split (cell-area CV
/// 0.07 → 1.7) and grew to 128 faces, and its base stage took 5.9 s instead of 0.2 s.
pub const MIN_CELL_SAMPLES: usize = 20_000;

impl Cells {
    /// Samples of M (each face split into k² sub-triangles, k = 1 unless M has fewer than
    /// [`COARSE_FACES`] faces, then enough for [`MIN_CELL_SAMPLES`]), each its centroid's
    /// point on the sphere weighted by its area on M, all in cell 0 until assigned.
    fn new(mesh: &TriMesh, sphere: &[DVec3]) -> Self {
        let k = if mesh.faces.len() < COARSE_FACES {
            (MIN_CELL_SAMPLES as f64 / mesh.faces.len().max(1) as f64)
                .sqrt()
                .ceil() as usize
        } else {
            1
        };
        let areas = mesh.face_areas();
        let per = k * k;
        let (dirs, weights): (Vec<DVec3>, Vec<f64>) = mesh
            .faces
            .par_iter()
            .enumerate()
            .flat_map_iter(|(f, &[a, b, c])| {
                let (sa, sb, sc) = (sphere[a as usize], sphere[b as usize], sphere[c as usize]);
                let w = areas[f] / per as f64;
                // Centroids of the k² sub-triangles, in barycentric thirds of 1/k.
                let kf = k as f64;
                (0..k).flat_map(move |i| {
                    (0..k - i).flat_map(move |j| {
                        let up = [(3 * i + 1, 3 * j + 1)];
                        let down = (i + j + 1 < k).then_some((3 * i + 2, 3 * j + 2));
                        up.into_iter().chain(down).map(move |(u, v)| {
                            let (u, v) = (u as f64 / (3.0 * kf), v as f64 / (3.0 * kf));
                            let d = (sa * (1.0 - u - v) + sb * u + sc * v).normalize();
                            (d, w)
                        })
                    })
                })
            })
            .unzip();
        Cells {
            cell: vec![0; dirs.len()],
            dirs,
            weights,
        }
    }

    fn assign(&mut self, pts: &[DVec3], faces: &[[u32; 3]], adj: &[[u32; 3]]) {
        let dirs = &self.dirs;
        let sides = edge_planes(pts, faces);
        self.cell
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, c)| *c = locate(dirs[i], (*c).min(faces.len() as u32 - 1), &sides, adj));
    }

    fn areas(&self, face_count: usize) -> Vec<f64> {
        let mut a = vec![0.0; face_count];
        for (i, &c) in self.cell.iter().enumerate() {
            a[c as usize] += self.weights[i];
        }
        a
    }
}

/// How much of M's area the flat triangles of S0 = F(C) cover (low when the base is too
/// coarse for the shape's protrusions).
fn wrap_cover(on_m: &[DVec3], faces: &[[u32; 3]], area_m: f64) -> f64 {
    TriMesh::new(on_m.to_vec(), faces.to_vec()).area() / area_m
}

/// Build the base mesh on the sphere for M (with sphere map `sphere`). `eval` maps points of
/// the sphere to M (the parameterization F); it is used to check that S0 wraps M: without a
/// face count target, the base keeps growing while the cell areas vary too much or while S0
/// covers less than `min_cover` of M's area (a base too coarse for the shape's protrusions).
///
/// Where the growth with Delaunay flips ([`BaseOptions::flip_rounds`]) reaches `max_faces`
/// with the cell areas still unequal (CV over `cv_target`), it is grown again without flips,
/// and that base is kept if its cells meet `cv_target` (our addition). A flip moves cell
/// boundaries by whole triangles, and the relaxation after it did not always settle the areas
/// again: a split then made them more unequal still, and the growth ran to `max_faces`.
/// Measured on M as split flat for level 5, the growth with flips ended at 128 faces on 11
/// of 30 meshes at hand (cell-area CV 0.11–3.3); without flips, 8 of those 11 met the target
/// with 20 to 88 faces, e.g. a 20:1 ellipsoid of 5,120 faces (`shapes::ellipsoid`) 0.547 at
/// 128 faces → 0.024 at 20, and decimated-knight.off 0.188 → 0.087 at 88. Scorpion, a
/// control cage and the coil of the stress shapes did not (0.17, 0.15, 0.38) and keep the
/// growth with flips; the other 19 grow as before.
pub fn build(
    mesh: &TriMesh,
    sphere: &[DVec3],
    opts: &BaseOptions,
    eval: &dyn Fn(&[DVec3]) -> Vec<DVec3>,
) -> BaseMesh {
    let grown = grow(mesh, sphere, opts, eval);
    let missed = opts.target_faces.is_none()
        && at_face_limit(grown.faces.len(), opts)
        && grown.cell_area_cv > opts.cv_target;
    if !missed || opts.flip_rounds == 0 {
        return grown;
    }
    let plain_opts = BaseOptions {
        flip_rounds: 0,
        ..opts.clone()
    };
    let plain = grow(mesh, sphere, &plain_opts, eval);
    if plain.cell_area_cv <= opts.cv_target {
        BaseMesh {
            flipped: Some((grown.faces.len(), grown.cell_area_cv)),
            ..plain
        }
    } else {
        grown
    }
}

/// Whether a growth without a face target stops at `faces` for the face limit: one more
/// split (two faces) would pass `max_faces`.
fn at_face_limit(faces: usize, opts: &BaseOptions) -> bool {
    faces + 2 > opts.max_faces
}

/// The growth of [`build`]: relaxation (and flips) and edge splits from the icosahedron.
fn grow(
    mesh: &TriMesh,
    sphere: &[DVec3],
    opts: &BaseOptions,
    eval: &dyn Fn(&[DVec3]) -> Vec<DVec3>,
) -> BaseMesh {
    let area_m = mesh.area();
    let (mut pts, mut faces) = icosahedron();
    let mut cells = Cells::new(mesh, sphere);
    let mut adj = face_adjacency(&faces);
    cells.assign(&pts, &faces, &adj);
    let mut splits = 0;
    let mut relax_steps = 0;
    loop {
        relax_steps += relax_round(&mut pts, &faces, &adj, &mut cells);
        if opts.flip_rounds > 0 {
            // Flip to a Delaunay triangulation of S0's vertices on M, then settle the areas.
            for _ in 0..opts.flip_rounds {
                if delaunay_flips(&pts, &mut faces, &eval(&pts)) == 0 {
                    break;
                }
                adj = face_adjacency(&faces);
                cells.cell.iter_mut().for_each(|c| *c = 0);
                cells.assign(&pts, &faces, &adj);
                relax_steps += relax_round(&mut pts, &faces, &adj, &mut cells);
            }
        }
        let areas = cells.areas(faces.len());
        let cv = coefficient_of_variation(&areas);
        let want_more = match opts.target_faces {
            Some(t) => faces.len() < t,
            None if at_face_limit(faces.len(), opts) => false,
            None if cv > opts.cv_target => true,
            None => wrap_cover(&eval(&pts), &faces, area_m) < opts.min_cover,
        };
        if !want_more {
            return BaseMesh {
                sphere: pts,
                faces,
                cell_area_cv: cv,
                splits,
                relax_steps,
                flipped: None,
            };
        }
        let budget = match opts.target_faces {
            Some(t) => t.saturating_sub(faces.len()) / 2,
            None => (opts.max_faces - faces.len()) / 2,
        }
        .max(1)
        .min((faces.len() / 10).max(1));
        let old = faces.len();
        splits += split_largest(&mut pts, &mut faces, &areas, budget);
        adj = face_adjacency(&faces);
        // Faces keep their ids where they survive; new faces start the walk from 0.
        for c in cells.cell.iter_mut() {
            if *c as usize >= old {
                *c = 0;
            }
        }
        cells.assign(&pts, &faces, &adj);
    }
}

/// Density-weighted umbrella relaxation of C on the sphere until the vertices settle.
/// Returns the number of steps taken.
fn relax_round(
    pts: &mut [DVec3],
    faces: &[[u32; 3]],
    adj: &[[u32; 3]],
    cells: &mut Cells,
) -> usize {
    let topo = Topology::new(pts.len(), faces);
    let mut vf: Vec<Vec<u32>> = vec![Vec::new(); pts.len()];
    for (f, face) in faces.iter().enumerate() {
        for &v in face {
            vf[v as usize].push(f as u32);
        }
    }
    const STEPS: usize = 120;
    for step in 0..STEPS {
        let areas = cells.areas(faces.len());
        let mean = areas.iter().sum::<f64>() / areas.len() as f64;
        let density: Vec<f64> = vf
            .iter()
            .map(|fs| fs.iter().map(|&f| areas[f as usize]).sum())
            .collect();
        let alpha = 0.5 * (1.0 - step as f64 / STEPS as f64).max(0.1);
        let old = pts.to_vec();
        // M-area per unit sphere area of each cell (a cell with no samples still wants to grow).
        let rho: Vec<f64> = faces
            .iter()
            .zip(&areas)
            .map(|(f, &a)| {
                let (p, q, r) = (old[f[0] as usize], old[f[1] as usize], old[f[2] as usize]);
                (a + 0.01 * mean) / (0.5 * (q - p).cross(r - p).length()).max(1e-300)
            })
            .collect();
        let mut max_move = 0.0f64;
        for v in 0..pts.len() {
            // Density-weighted umbrella (eq. 1), as in the paper ...
            let mut c = DVec3::ZERO;
            let mut w = 0.0;
            let mut shortest = f64::INFINITY;
            for &j in topo.neighbours(v) {
                c += old[j as usize] * density[j as usize];
                w += density[j as usize];
                shortest = shortest.min((old[j as usize] - old[v]).length());
            }
            if w <= 0.0 {
                continue;
            }
            let umbrella = alpha * (c / w - old[v]);
            // ... plus a damped Gauss-Newton step on sum_f (A_f - mean)^2, which the umbrella
            // alone does not drive to zero once the base has been split.
            let mut g = DVec3::ZERO;
            let mut h = 0.0;
            for &f in &vf[v] {
                let face = faces[f as usize];
                let k = face.iter().position(|&x| x as usize == v).unwrap_or(0);
                let (b, cc) = (
                    old[face[(k + 1) % 3] as usize],
                    old[face[(k + 2) % 3] as usize],
                );
                let n = (b - old[v]).cross(cc - old[v]).normalize_or_zero();
                let da = 0.5 * n.cross(cc - b) * rho[f as usize];
                g += (areas[f as usize] - mean) * da;
                h += da.length_squared();
            }
            let mut step_v = umbrella * 0.3;
            if h > 0.0 {
                step_v -= 0.5 * g / h;
            }
            let len = step_v.length();
            if len > 0.25 * shortest {
                step_v *= 0.25 * shortest / len;
            }
            let p = (old[v] + step_v).normalize();
            max_move = max_move.max((p - old[v]).length());
            pts[v] = p;
        }
        // Undo moves around any cell that would flip on the sphere.
        for _ in 0..8 {
            let bad: Vec<usize> = faces
                .iter()
                .enumerate()
                .filter(|(_, f)| {
                    det(pts[f[0] as usize], pts[f[1] as usize], pts[f[2] as usize]) <= 0.0
                })
                .map(|(i, _)| i)
                .collect();
            if bad.is_empty() {
                break;
            }
            for f in bad {
                for &v in &faces[f] {
                    pts[v as usize] = old[v as usize];
                }
            }
        }
        cells.assign(pts, faces, adj);
        if max_move < 1e-5 {
            return step + 1;
        }
    }
    STEPS
}

/// Split up to `budget` edges with the largest summed area of their two cells (the paper's
/// rule), no cell twice. The new vertex is the spherical midpoint; both cells are bisected.
/// Returns splits made.
/// One pass of edge flips towards a Delaunay triangulation of the base vertices' points on M
/// (`on_m`): an edge is flipped when the two angles opposite it, measured on the flat
/// triangles of S0, sum to more than π, and the flipped faces are positive on the sphere.
/// Returns the number of flips.
fn delaunay_flips(pts: &[DVec3], faces: &mut [[u32; 3]], on_m: &[DVec3]) -> usize {
    let angle = |o: DVec3, p: DVec3, q: DVec3| (p - o).angle_between(q - o);
    let mut flips = 0;
    let mut by_edge: HashMap<(u32, u32), usize> = HashMap::new();
    let mut valence = vec![0usize; pts.len()];
    for (f, t) in faces.iter().enumerate() {
        for k in 0..3 {
            by_edge.insert((t[k], t[(k + 1) % 3]), f);
            valence[t[k] as usize] += 1;
        }
    }
    let mut touched = vec![false; faces.len()];
    for f in 0..faces.len() {
        for k in 0..3 {
            if touched[f] {
                break;
            }
            let Some((g, [a, b, c, d])) = flip_candidate(faces, &by_edge, &valence, f, k) else {
                continue;
            };
            if touched[g] {
                continue;
            }
            let (pa, pb, pc, pd) = (
                on_m[a as usize],
                on_m[b as usize],
                on_m[c as usize],
                on_m[d as usize],
            );
            if angle(pc, pa, pb) + angle(pd, pa, pb) <= std::f64::consts::PI + 1e-9 {
                continue;
            }
            let (sa, sb, sc, sd) = (
                pts[a as usize],
                pts[b as usize],
                pts[c as usize],
                pts[d as usize],
            );
            if !positive_on_sphere(sa, sd, sc) || !positive_on_sphere(sd, sb, sc) {
                continue;
            }
            flip_edge(&mut faces[..], &mut valence, f, g, [a, b, c, d]);
            by_edge.insert((c, d), f);
            by_edge.insert((d, c), g);
            touched[f] = true;
            touched[g] = true;
            flips += 1;
        }
    }
    flips
}

/// Flip edge a–b of faces `f` = (a, b, c) and `g` = (b, a, d) to c–d: they become (a, d, c)
/// and (d, b, c), and the valences follow.
fn flip_edge(faces: &mut [[u32; 3]], valence: &mut [usize], f: usize, g: usize, quad: [u32; 4]) {
    let [a, b, c, d] = quad;
    faces[f] = [a, d, c];
    faces[g] = [d, b, c];
    valence[a as usize] -= 1;
    valence[b as usize] -= 1;
    valence[c as usize] += 1;
    valence[d as usize] += 1;
}

fn split_largest(
    pts: &mut Vec<DVec3>,
    faces: &mut Vec<[u32; 3]>,
    areas: &[f64],
    budget: usize,
) -> usize {
    let mut by_edge: HashMap<(u32, u32), u32> = HashMap::new();
    for (f, face) in faces.iter().enumerate() {
        for k in 0..3 {
            by_edge.insert((face[k], face[(k + 1) % 3]), f as u32);
        }
    }
    let mut edges: Vec<(f64, u32, u32, u32, u32)> = Vec::new();
    for (&(a, b), &f) in &by_edge {
        if a < b
            && let Some(&g) = by_edge.get(&(b, a))
        {
            edges.push((areas[f as usize] + areas[g as usize], a, b, f, g));
        }
    }
    // Largest first; ties by vertex ids so the result does not depend on hash order.
    edges.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let mut touched = vec![false; faces.len()];
    let mut done = 0;
    for &(_, a, b, f, g) in &edges {
        if done == budget {
            break;
        }
        if touched[f as usize] || touched[g as usize] {
            continue;
        }
        touched[f as usize] = true;
        touched[g as usize] = true;
        let m = pts.len() as u32;
        pts.push((pts[a as usize] + pts[b as usize]).normalize());
        for (face_id, from, to) in [(f, a, b), (g, b, a)] {
            // Face (from, to, x) becomes (from, m, x) and a new face (m, to, x).
            let face = faces[face_id as usize];
            let k = (0..3)
                .find(|&k| face[k] == from && face[(k + 1) % 3] == to)
                .unwrap_or(0);
            let x = face[(k + 2) % 3];
            faces[face_id as usize] = [from, m, x];
            faces.push([m, to, x]);
        }
        done += 1;
    }
    done
}

/// Farthest-point samples of M in the metric of its edge graph (Dijkstra with edge lengths):
/// `count` vertex ids, the first the vertex farthest from vertex 0.
pub fn farthest_points(mesh: &TriMesh, count: usize) -> Vec<u32> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let n = mesh.positions.len();
    let topo = Topology::new(n, &mesh.faces);
    let p = &mesh.positions;
    // Distances are kept as ordered bits of non-negative f64 so the heap can hold them.
    let grow = |dist: &mut [f64], src: u32| {
        let mut heap = BinaryHeap::new();
        dist[src as usize] = 0.0;
        heap.push(Reverse((0u64, src)));
        while let Some(Reverse((d, v))) = heap.pop() {
            let d = f64::from_bits(d);
            if d > dist[v as usize] {
                continue;
            }
            for &w in topo.neighbours(v as usize) {
                let nd = d + (p[w as usize] - p[v as usize]).length();
                if nd < dist[w as usize] {
                    dist[w as usize] = nd;
                    heap.push(Reverse((nd.to_bits(), w)));
                }
            }
        }
    };
    let argmax = |dist: &[f64]| {
        (0..n)
            .max_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(b.cmp(&a)))
            .unwrap_or(0) as u32
    };
    let mut dist = vec![f64::INFINITY; n];
    grow(&mut dist, 0);
    let first = argmax(&dist);
    let mut samples = vec![first];
    dist.iter_mut().for_each(|d| *d = f64::INFINITY);
    grow(&mut dist, first);
    while samples.len() < count.min(n) {
        let s = argmax(&dist);
        if dist[s as usize] <= 0.0 {
            break;
        }
        samples.push(s);
        grow(&mut dist, s);
    }
    samples
}

/// Convex hull of points on the unit sphere (incremental), faces counter-clockwise seen from
/// outside. `None` when the hull does not contain the centre strictly (the points lie in a
/// hemisphere) or a point is not a hull vertex (numerically).
pub fn sphere_hull(pts: &[DVec3]) -> Option<Vec<[u32; 3]>> {
    let n = pts.len();
    if n < 4 {
        return None;
    }
    // A first tetrahedron: point 0, the farthest from it, the farthest from that line, and
    // the farthest from that plane.
    let i0 = 0usize;
    let i1 = (1..n).max_by(|&a, &b| {
        (pts[a] - pts[i0])
            .length_squared()
            .total_cmp(&(pts[b] - pts[i0]).length_squared())
    })?;
    let d01 = pts[i1] - pts[i0];
    let i2 = (1..n).filter(|&k| k != i1).max_by(|&a, &b| {
        d01.cross(pts[a] - pts[i0])
            .length_squared()
            .total_cmp(&d01.cross(pts[b] - pts[i0]).length_squared())
    })?;
    let nrm = d01.cross(pts[i2] - pts[i0]);
    let i3 = (1..n).filter(|&k| k != i1 && k != i2).max_by(|&a, &b| {
        nrm.dot(pts[a] - pts[i0])
            .abs()
            .total_cmp(&nrm.dot(pts[b] - pts[i0]).abs())
    })?;
    let vol = |a: usize, b: usize, c: usize, d: usize| {
        (pts[b] - pts[a])
            .cross(pts[c] - pts[a])
            .dot(pts[d] - pts[a])
    };
    if vol(i0, i1, i2, i3).abs() < 1e-12 {
        return None;
    }
    let mut faces: Vec<[u32; 3]> = if vol(i0, i1, i2, i3) < 0.0 {
        // i3 below the plane (i0, i1, i2): that face points away from it.
        vec![[i0, i1, i2], [i0, i3, i1], [i1, i3, i2], [i2, i3, i0]]
    } else {
        vec![[i0, i2, i1], [i0, i1, i3], [i1, i2, i3], [i2, i0, i3]]
    }
    .into_iter()
    .map(|[a, b, c]| [a as u32, b as u32, c as u32])
    .collect();
    let sees = |f: &[u32; 3], q: usize| vol(f[0] as usize, f[1] as usize, f[2] as usize, q) > 1e-15;
    for q in 0..n {
        if [i0, i1, i2, i3].contains(&q) {
            continue;
        }
        let visible: Vec<bool> = faces.iter().map(|f| sees(f, q)).collect();
        if !visible.iter().any(|&v| v) {
            return None;
        }
        let mut directed: HashSet<(u32, u32)> = HashSet::new();
        for (f, _) in faces.iter().zip(&visible).filter(|(_, v)| **v) {
            for k in 0..3 {
                directed.insert((f[k], f[(k + 1) % 3]));
            }
        }
        let mut next: Vec<[u32; 3]> = Vec::with_capacity(faces.len() + 2);
        for (f, &v) in faces.iter().zip(&visible) {
            if !v {
                next.push(*f);
            }
        }
        // Horizon: edges of visible faces whose twin is not on a visible face.
        let mut horizon: Vec<(u32, u32)> = directed
            .iter()
            .filter(|&&(a, b)| !directed.contains(&(b, a)))
            .copied()
            .collect();
        horizon.sort_unstable();
        for (a, b) in horizon {
            next.push([a, b, q as u32]);
        }
        faces = next;
    }
    let ok = faces.len() == 2 * n - 4
        && faces
            .iter()
            .all(|f| det(pts[f[0] as usize], pts[f[1] as usize], pts[f[2] as usize]) > 0.0);
    ok.then_some(faces)
}

/// Base mesh of `faces` faces from farthest-point samples of M (a departure from the paper's
/// Sect. 6): its `faces / 2 + 2` vertices are vertices of M spread evenly in M's own metric,
/// so a long, thin protrusion gets base vertices along its length and at its tip, which
/// equal-area splitting on the sphere does not give. They are joined by the convex hull of
/// their sphere points (a spherical Delaunay triangulation, so valid on the sphere), flipped
/// towards a Delaunay triangulation of their points on M. `None` if the hull is not a valid
/// triangulation of all the samples (they lie in a hemisphere of the sphere map, or two are
/// too close to tell apart).
pub fn build_sampled(
    mesh: &TriMesh,
    sphere: &[DVec3],
    faces: usize,
    opts: &BaseOptions,
) -> Option<BaseMesh> {
    let count = faces / 2 + 2;
    let samples = farthest_points(mesh, count);
    if samples.len() < count {
        return None;
    }
    let pts: Vec<DVec3> = samples.iter().map(|&s| sphere[s as usize]).collect();
    let mut faces = sphere_hull(&pts)?;
    let on_m: Vec<DVec3> = samples
        .iter()
        .map(|&s| mesh.positions[s as usize])
        .collect();
    for _ in 0..opts.flip_rounds.max(1) * 4 {
        if delaunay_flips(&pts, &mut faces, &on_m) == 0 {
            break;
        }
    }
    let mut cells = Cells::new(mesh, sphere);
    let adj = face_adjacency(&faces);
    cells.assign(&pts, &faces, &adj);
    let cv = coefficient_of_variation(&cells.areas(faces.len()));
    Some(BaseMesh {
        sphere: pts,
        faces,
        cell_area_cv: cv,
        splits: 0,
        relax_steps: 0,
        flipped: None,
    })
}

/// Lengths of the base edges measured on a level `k` wrapped over the base: each base edge is
/// a chain of 2^k edges of level k, found as the edges between faces of two base patches.
fn patch_edge_lengths(
    base_faces: &[[u32; 3]],
    level: &TriMesh,
    k: u32,
) -> HashMap<(u32, u32), f64> {
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let shift = 2 * k;
    // The base edge between two adjacent base faces.
    let mut between: HashMap<(usize, usize), (u32, u32)> = HashMap::new();
    for (f, (t, adj)) in base_faces
        .iter()
        .zip(face_adjacency(base_faces))
        .enumerate()
    {
        for i in 0..3 {
            let g = adj[i] as usize;
            if g != u32::MAX as usize {
                between.insert((g.min(f), g.max(f)), key(t[i], t[(i + 1) % 3]));
            }
        }
    }
    let mut len = HashMap::new();
    let mut seen: HashMap<(u32, u32), usize> = HashMap::new();
    for (f, t) in level.faces.iter().enumerate() {
        let p = f >> shift;
        for i in 0..3 {
            let e = key(t[i], t[(i + 1) % 3]);
            if let Some(q) = seen.insert(e, p)
                && q != p
                && let Some(&be) = between.get(&(q.min(p), q.max(p)))
            {
                let l = (level.positions[e.0 as usize] - level.positions[e.1 as usize]).length();
                *len.entry(be).or_insert(0.0) += l;
            }
        }
    }
    len
}

/// Intrinsic Delaunay flips of a base mesh (our addition), with its edge lengths measured on
/// a level `k` shrink-wrapped over it: an edge is the curve its patches really share on M, so
/// a base whose points on M looked Delaunay (`delaunay_flips` measures straight chords) can
/// still have patches that are long and thin. The edge whose opposite angles, in the
/// triangles made of these lengths, most exceed π together is flipped first (the new
/// diagonal's length from laying the two triangles out flat), while the two new faces are
/// positively oriented on the sphere, the quad is convex and no vertex drops below three
/// edges. Returns the flipped base and the number of flips, `None` when none was needed.
pub fn intrinsic_flips(base: &BaseMesh, level: &TriMesh, k: u32) -> Option<(BaseMesh, usize)> {
    use std::f64::consts::PI;
    if level.faces.len() != base.faces.len() << (2 * k) {
        return None;
    }
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let mut len = patch_edge_lengths(&base.faces, level, k);
    // Angle opposite side `opp` of a triangle with the other sides x and y.
    let angle = |opp: f64, x: f64, y: f64| {
        ((x * x + y * y - opp * opp) / (2.0 * x * y))
            .clamp(-1.0, 1.0)
            .acos()
    };
    let s = &base.sphere;
    let positive =
        |a: u32, b: u32, c: u32| positive_on_sphere(s[a as usize], s[b as usize], s[c as usize]);
    let mut faces = base.faces.clone();
    let mut valence = vec![0usize; s.len()];
    faces
        .iter()
        .flatten()
        .for_each(|&v| valence[v as usize] += 1);
    let mut flips = 0;
    for _ in 0..4 * faces.len() {
        let mut by_edge: HashMap<(u32, u32), usize> = HashMap::new();
        for (f, t) in faces.iter().enumerate() {
            for i in 0..3 {
                by_edge.insert((t[i], t[(i + 1) % 3]), f);
            }
        }
        let l = |x: u32, y: u32| len.get(&key(x, y)).copied().unwrap_or(0.0);
        let mut worst: Option<(f64, usize, usize, [u32; 4], f64)> = None;
        for f in 0..faces.len() {
            for i in 0..3 {
                let Some((g, [a, b, c, d])) = flip_candidate(&faces, &by_edge, &valence, f, i)
                else {
                    continue;
                };
                if a > b {
                    continue;
                }
                let (ab, bc, ca, ad, db) = (l(a, b), l(b, c), l(c, a), l(a, d), l(d, b));
                if [ab, bc, ca, ad, db].iter().any(|&x| x <= 0.0) {
                    continue;
                }
                let excess = angle(ab, bc, ca) + angle(ab, ad, db) - PI;
                let at_a = angle(bc, ab, ca) + angle(db, ab, ad);
                let at_b = angle(ca, ab, bc) + angle(ad, ab, db);
                if excess <= 1e-6 || at_a >= PI || at_b >= PI {
                    continue;
                }
                if !positive(a, d, c) || !positive(d, b, c) {
                    continue;
                }
                if worst.is_none_or(|w| excess > w.0) {
                    let cd = (ca * ca + ad * ad - 2.0 * ca * ad * at_a.cos())
                        .max(0.0)
                        .sqrt();
                    worst = Some((excess, f, g, [a, b, c, d], cd));
                }
            }
        }
        let Some((_, f, g, [a, b, c, d], cd)) = worst else {
            break;
        };
        flip_edge(&mut faces, &mut valence, f, g, [a, b, c, d]);
        len.insert(key(c, d), cd);
        flips += 1;
    }
    (flips > 0).then(|| {
        (
            BaseMesh {
                faces,
                ..base.clone()
            },
            flips,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `locate` with the precomputed edge planes finds, from any start, the face whose three
    /// edge determinants are all non-negative, on the icosahedron and on a jittered copy
    /// (not Delaunay, where walks can take long ways round).
    #[test]
    fn locate_walks_to_the_face_that_holds_the_point() {
        let (pts, faces) = icosahedron();
        let mut state = 7u64;
        let mut rnd = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let jittered: Vec<DVec3> = pts
            .iter()
            .map(|&p| (p + DVec3::new(rnd(), rnd(), rnd()) * 0.3).normalize())
            .collect();
        for (what, pts) in [("icosahedron", pts), ("jittered", jittered)] {
            assert!(
                faces.iter().all(|f| det(
                    pts[f[0] as usize],
                    pts[f[1] as usize],
                    pts[f[2] as usize]
                ) > 0.0),
                "{what}: every face positive"
            );
            let adj = face_adjacency(&faces);
            let sides = edge_planes(&pts, &faces);
            for i in 0..2000 {
                let q = DVec3::new(rnd(), rnd(), rnd()).normalize();
                let start = (i % faces.len()) as u32;
                let f = locate(q, start, &sides, &adj) as usize;
                let t = faces[f];
                for k in 0..3 {
                    let d = det(q, pts[t[k] as usize], pts[t[(k + 1) % 3] as usize]);
                    assert!(d >= 0.0, "{what}, query {i}: face {f} edge {k} det {d}");
                    assert_eq!(d, q.dot(sides[f][k]), "{what}: the plane gives det's bits");
                }
            }
        }
    }
}
