//! Snapping the finest level onto the corners and tips of M (our addition to Sect. 4).
//!
//! The relaxation and the normal-ray projection keep every vertex of S on M, but they spread
//! the vertices evenly and nothing puts one on a corner of M: a sharp corner or the tip of a
//! protrusion is cut by about one edge of S, and there the Hausdorff distance peaks (a cube
//! at level 5: 1.19% of the diagonal, all of it at the corners).
//!
//! After the finest level's repair, every vertex of M farther than the coverage bound from
//! the face of S that owns it is taken in order of that distance, and the corner of that face
//! whose fan keeps the largest smallest angle is moved onto it, where the move is at most
//! `MAX_JUMP` mean edge lengths long (the face can lie across a gap of M), keeps the fan
//! positive on the sphere and passes the coverage bound (see `coverage_move`). A vertex of S
//! snaps at most once. The 2-rings of the snapped vertices are then repaired around them
//! (`optimize_sphere`, the snapped vertices held), and each connected part of those regions
//! is kept only if it is no worse shaped than before: no more folded edges, no more angles
//! under 5°, and a smallest angle of at least [`SNAP_MIN_DEG`] or no smaller than it was.
//! Otherwise the part is put back as it was, and the next round (of `SNAP_ROUNDS`) tries the
//! vertices of M still uncovered without the vertices of S whose snap was put back.
//!
//! With `WrapOptions::cover_edges`, a vertex of M that no corner can reach all the way gets
//! the corner moved part of the way (3/4, 1/2 or 1/4 of it on the sphere, evaluated on M)
//! where that passes the same checks: on penguin's control cage no corner of the face owning
//! a cone vertex could move onto it without turning a face over on the sphere, and that
//! vertex stayed 1.17% of the diagonal from S5 (0.99% with the partial move).

use super::{
    Level, MoveRules, Reassigned, Surfaces, Vec4, by_face, coverage_move, local_folds,
    locate_cover, move_keeps_fan, optimize_sphere, owner_errors, pos, reach, v3, v4,
};
use crate::kernels::{Kernels, NO_FACE, SurfacePoint, sphere_eval::hinted};
use glam::Vec3;

/// The smallest angle (degrees) a snapped part may be left with, unless it was already lower.
/// Below the 20° shape goal on purpose: the faces around a sharp tip are narrow by nature, and
/// at 20° most of the repaired parts around knight's tips in a random pose were put back
/// (angles under 5° are guarded separately).
pub const SNAP_MIN_DEG: f32 = 10.0;

/// Rounds of snapping: a round after one that put a part back tries the vertices of M still
/// uncovered again, without the vertices of S whose snap was put back.
const SNAP_ROUNDS: usize = 3;

/// Sweeps of the repair around the snapped vertices.
const SNAP_REPAIR_SWEEPS: u32 = 30;

/// The point of M at its vertex `m`, on the face `f` that has it as a corner.
fn at_vertex(surfaces: &Surfaces, f: u32, m: usize) -> SurfacePoint {
    let t = surfaces.surface_bvh.faces[f as usize];
    let uv = if t[1] as usize == m {
        [1.0, 0.0]
    } else if t[2] as usize == m {
        [0.0, 1.0]
    } else {
        [0.0, 0.0]
    };
    SurfacePoint {
        pos: v3(surfaces.surface[m]).to_array(),
        face: f,
        uv,
        t: 0.0,
        hit: 1,
    }
}

/// The angles (degrees) of the faces around vertex `v` when it sits at `p`, the other
/// vertices at `points`: (smallest, how many under 5°).
fn fan_angles(level: &Level, points: &[SurfacePoint], v: usize, p: Vec3) -> (f32, usize) {
    let (lo, hi) = (
        level.topo.ring_offsets[v] as usize,
        level.topo.ring_offsets[v + 1] as usize,
    );
    let angle = |o: Vec3, a: Vec3, b: Vec3| {
        let (u, w) = (a - o, b - o);
        let c = u.dot(w) / (u.length() * w.length()).max(f32::MIN_POSITIVE);
        c.clamp(-1.0, 1.0).acos().to_degrees()
    };
    let mut smallest = f32::INFINITY;
    let mut under_5 = 0;
    for &[a, b] in &level.fan[lo..hi] {
        let (pa, pb) = (pos(&points[a as usize]), pos(&points[b as usize]));
        let m = angle(p, pa, pb).min(angle(pa, pb, p)).min(angle(pb, p, pa));
        smallest = smallest.min(m);
        under_5 += usize::from(m < 5.0);
    }
    (smallest, under_5)
}

/// Snap vertices of the level onto the vertices of M it leaves uncovered (see the module
/// doc); `tau` is the coverage bound (absolute). Returns how many snaps were kept.
pub(super) fn salient(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &mut Level,
    tau: f32,
) -> usize {
    let mut first_face = vec![NO_FACE; surfaces.surface.len()];
    for (f, t) in surfaces.surface_bvh.faces.iter().enumerate().rev() {
        for &m in &t[..3] {
            first_face[m as usize] = f as u32;
        }
    }
    let n = level.points.len();
    // Vertices of S whose snap was put back (they are not tried again). Those snapped in an
    // earlier round hold (`Level::held`).
    let mut refused = vec![false; n];
    let mut kept = 0;
    for _ in 0..SNAP_ROUNDS {
        let (k, put_back) = round(kernels, surfaces, level, tau, &first_face, &mut refused);
        kept += k;
        if !put_back {
            break;
        }
    }
    kept
}

/// One round of [`salient`]: snap, repair around the snaps, keep the parts no worse shaped
/// than they were. Returns the snaps kept and whether a part was put back.
fn round(
    kernels: &dyn Kernels,
    surfaces: &Surfaces,
    level: &mut Level,
    tau: f32,
    first_face: &[u32],
    refused: &mut [bool],
) -> (usize, bool) {
    let mut owner = locate_cover(kernels, surfaces, level);
    let mut err = owner_errors(surfaces, level, &owner);
    // Only M's own vertices are snapped onto (the rest of the coverage set lies along
    // M's edges).
    let mut order: Vec<usize> = (0..first_face.len()).filter(|&m| err[m] > tau).collect();
    order.sort_by(|&a, &b| err[b].total_cmp(&err[a]).then(a.cmp(&b)));
    let n = level.points.len();
    let before = (level.points.clone(), level.pre.clone());
    let mut snapped = vec![false; n];
    let mut owned = by_face(&owner, level.faces.len());
    let mut count = 0;
    for m in order {
        let f = owner[m];
        if err[m] <= tau || f == NO_FACE || first_face[m] == NO_FACE {
            continue;
        }
        let to = at_vertex(surfaces, first_face[m], m);
        let to_pre = surfaces.pre_image(&to);
        // Whether corner v may move to `at` (within reach, its fan positive on the sphere),
        // and the smallest angle of its fan there.
        let fits = |v: usize, at: &SurfacePoint, at_pre: Vec3| {
            let here = pos(&level.points[v]);
            let ok = (pos(at) - here).length()
                <= reach(here, level.topo.neighbours(v), &level.points)
                && move_keeps_fan::<false>(
                    surfaces,
                    level,
                    v,
                    (at, at_pre),
                    &level.points,
                    &level.pre,
                    &[],
                );
            ok.then(|| fan_angles(level, &level.points, v, pos(at)).0)
        };
        let free = |v: usize| !(snapped[v] || level.held[v] || refused[v]);
        let corners = level.faces[f as usize].map(|v| v as usize);
        let mut best: Option<(f32, usize, Reassigned, SurfacePoint, Vec4)> = None;
        for v in corners.into_iter().filter(|&v| free(v)) {
            let Some(angle) = fits(v, &to, v3(to_pre)) else {
                continue;
            };
            if best.as_ref().is_some_and(|b| b.0 >= angle) {
                continue;
            }
            let target = (&to, v3(to_pre));
            if let Some(r) = coverage_move(surfaces, level, v, target, &owned, &err, tau) {
                best = Some((angle, v, r, to, to_pre));
            }
        }
        if best.is_none() && level.cover_edges {
            // No corner can move all the way: the farthest part of the way that fits.
            for v in corners.into_iter().filter(|&v| free(v)) {
                for lambda in [0.75f32, 0.5, 0.25] {
                    let p = (v3(level.pre[v]) * (1.0 - lambda) + v3(to_pre) * lambda).normalize();
                    let hit = kernels.sphere_eval(
                        &[hinted(p, level.points[v].face)],
                        &surfaces.sphere_bvh,
                        &surfaces.surface,
                    )[0];
                    if hit.hit != 1 {
                        continue;
                    }
                    let Some(angle) = fits(v, &hit, p) else {
                        continue;
                    };
                    if best.as_ref().is_none_or(|b| b.0 < angle)
                        && let Some(r) =
                            coverage_move(surfaces, level, v, (&hit, p), &owned, &err, tau)
                    {
                        best = Some((angle, v, r, hit, v4(p)));
                    }
                    break;
                }
            }
        }
        let Some((_, v, reassigned, to, to_pre)) = best else {
            continue;
        };
        level.points[v] = to;
        level.pre[v] = to_pre;
        snapped[v] = true;
        count += 1;
        let mut stale = false;
        for (mm, ff, e) in reassigned {
            stale |= owner[mm as usize] != ff;
            owner[mm as usize] = ff;
            err[mm as usize] = e;
        }
        if stale {
            owned = by_face(&owner, level.faces.len());
        }
    }
    if count == 0 {
        return (0, false);
    }
    // The 2-rings of the snapped vertices are repaired around them.
    let mut region = vec![false; n];
    for v in (0..n).filter(|&v| snapped[v]) {
        region[v] = true;
        for &j in level.topo.neighbours(v) {
            region[j as usize] = true;
            for &k in level.topo.neighbours(j as usize) {
                region[k as usize] = true;
            }
        }
    }
    let mask: Vec<bool> = (0..n)
        .map(|v| region[v] && !snapped[v] && !level.held[v])
        .collect();
    let rules = MoveRules {
        tether: 0.0,
        fidelity: Some(tau),
        fix_folds: true,
    };
    optimize_sphere(
        kernels,
        surfaces,
        level,
        SNAP_REPAIR_SWEEPS,
        Some(&mask),
        rules,
    );
    // Each connected part of the regions is kept only if it is no worse shaped than it was.
    // Faces outside the regions did not move, so putting a whole part back restores it.
    let mut seen = vec![false; n];
    let mut kept = 0;
    let mut put_back = false;
    for seed in 0..n {
        if !region[seed] || seen[seed] {
            continue;
        }
        seen[seed] = true;
        let mut part = vec![seed];
        let mut i = 0;
        while i < part.len() {
            for &j in level.topo.neighbours(part[i]) {
                let j = j as usize;
                if region[j] && !seen[j] {
                    seen[j] = true;
                    part.push(j);
                }
            }
            i += 1;
        }
        let shape = |points: &[SurfacePoint]| {
            part.iter().fold((f32::INFINITY, 0, 0), |(a, u, f), &v| {
                let p = pos(&points[v]);
                let (smallest, under_5) = fan_angles(level, points, v, p);
                let folds = local_folds(v, p, &level.topo, &level.fan, points);
                (a.min(smallest), u + under_5, f + folds)
            })
        };
        let (a0, u0, f0) = shape(&before.0);
        let (a1, u1, f1) = shape(&level.points);
        let snaps = part.iter().copied().filter(|&v| snapped[v]);
        if f1 <= f0 && u1 <= u0 && a1 >= SNAP_MIN_DEG.min(a0) {
            for v in snaps {
                level.held[v] = true;
                kept += 1;
            }
        } else {
            for v in snaps {
                refused[v] = true;
            }
            for &v in &part {
                level.points[v] = before.0[v];
                level.pre[v] = before.1[v];
            }
            put_back = true;
        }
    }
    (kept, put_back)
}
