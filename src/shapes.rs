//! Shapes built in code, for tests, benches and demos.
//!
//! - [`icosahedron`], [`icosphere`], [`ellipsoid`]: convex, star-shaped from the origin.
//! - [`demo_shape`]: a closed genus-0 surface that is *not* star-shaped from any point (a hook:
//!   a long thin finger that turns into a thick deep U), so that the radial projection of a
//!   sphere-parameterization approach has no valid centre, while shrink wrapping still works.
//! - [`coil`]: a long tube wound around an axis, far from star-shaped.
//! - [`is_star_shaped_from`], [`max_radial_crossings`]: to show that.

use crate::mesh::TriMesh;
use glam::DVec3;
use rayon::prelude::*;
use std::collections::HashMap;
use std::f64::consts::{FRAC_PI_4, PI};

/// The regular icosahedron with unit circumradius, faces counter-clockwise seen from outside.
pub fn icosahedron() -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let raw = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let positions = raw
        .iter()
        .map(|p| DVec3::from_array(*p).normalize())
        .collect();
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    TriMesh::new(positions, faces)
}

/// One 1-to-4 midpoint split (new vertices at edge midpoints, not projected), in
/// [`crate::subdivide::split`]'s order.
pub(crate) fn split_1_to_4(mesh: &TriMesh) -> TriMesh {
    let mut positions = mesh.positions.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.faces.len() * 2);
    let mut midpoint = |a: u32, b: u32, positions: &mut Vec<DVec3>| -> u32 {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            positions.push(0.5 * (positions[a as usize] + positions[b as usize]));
            (positions.len() - 1) as u32
        })
    };
    let mut faces = Vec::with_capacity(mesh.faces.len() * 4);
    for &[a, b, c] in &mesh.faces {
        let ab = midpoint(a, b, &mut positions);
        let bc = midpoint(b, c, &mut positions);
        let ca = midpoint(c, a, &mut positions);
        faces.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    TriMesh::new(positions, faces)
}

/// The unit sphere as an icosahedron split 1-to-4 `subdivisions` times, each new vertex pushed
/// onto the sphere: 20·4^k faces, 10·4^k + 2 vertices.
pub fn icosphere(subdivisions: u32) -> TriMesh {
    let mut m = icosahedron();
    for _ in 0..subdivisions {
        m = split_1_to_4(&m);
        for p in &mut m.positions {
            *p = p.normalize();
        }
    }
    m
}

/// The ellipsoid with semi-axes `axes` (all positive), the [`icosphere`] scaled per axis.
pub fn ellipsoid(axes: DVec3, subdivisions: u32) -> TriMesh {
    assert!(
        axes.min_element() > 0.0,
        "ellipsoid: semi-axes must be positive, got {axes}"
    );
    let mut m = icosphere(subdivisions);
    for p in &mut m.positions {
        *p *= axes;
    }
    m
}

/// A raised-cosine curvature bump over `[start, start + len]` that turns the heading by
/// `turn` radians in total: its integral (the heading change) up to arclength `s`.
fn bump_turn(s: f64, start: f64, len: f64, turn: f64) -> f64 {
    let u = ((s - start) / len).clamp(0.0, 1.0);
    turn * (u - (2.0 * PI * u).sin() / (2.0 * PI))
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The centre line of [`demo_shape`]: a planar curve in z = 0 by arclength, with a tube radius.
struct Hook;

impl Hook {
    const FINGER_R: f64 = 0.15;
    const BODY_R: f64 = 0.5;
    /// Finger [0, 3], radius ramp [3, 4.2], first arm [4.2, 6.7], U-turn [6.7, 13.7], second
    /// arm [13.7, 17.2].
    const LENGTH: f64 = 17.2;

    fn radius(s: f64) -> f64 {
        Self::FINGER_R + (Self::BODY_R - Self::FINGER_R) * smoothstep((s - 3.0) / 1.2)
    }

    /// Heading angle: the finger bends gently (−0.6 rad), the U turns by π.
    fn heading(s: f64) -> f64 {
        bump_turn(s, 0.5, 2.5, -0.6) + bump_turn(s, 6.7, 7.0, PI)
    }
}

/// A closed genus-0 mesh that is not star-shaped: a "hook" made of a long thin finger
/// (radius 0.15, length 3, gently bent) that swells smoothly into a thick tube (radius 0.5)
/// bent into a deep U (arms 2.5 and 3.5 long, 180° turn with a raised-cosine curvature
/// profile, tightest centre-line bend radius 1.11 > 0.5). About 17k faces.
///
/// Construction, chosen so that every triangle is well shaped (min angle > 25°):
/// 1. The surface is a tube around a planar centre line C(s) with radius r(s) and frame
///    (N1, N2, T) = (left normal, +z, tangent), closed by hemispherical caps.
/// 2. Its mesh is the boundary of an integer box `[0,n]² × [0,M]` (n = 8 cells per quarter of
///    the circumference) mapped like an equal-angle cubed sphere: a lattice point gives the
///    direction `tan(u·π/4)·N1 + tan(v·π/4)·N2 + tan(w·π/4)·T` (u, v, w ∈ [-1, 1]); the first
///    and last n/2 lattice layers along the box are the caps (w ≠ 0, at C(0) and C(S)), the
///    layers between are tube rings (w = 0) at arclengths spaced by r(s)·π/(2n), so the cells
///    stay square where the radius changes.
/// 3. Each mapped quad is split along its shorter diagonal.
///
/// The map is injective (bend radius > tube radius, distant parts of the centre line far
/// apart), so the mesh does not self-intersect; the tests check this with a BVH.
pub fn demo_shape() -> TriMesh {
    demo_shape_with(8)
}

/// [`demo_shape`] with `n` (even, ≥ 2) cells per quarter circumference; faces ≈ 270·n².
pub fn demo_shape_with(n: u32) -> TriMesh {
    assert!(
        n >= 2 && n.is_multiple_of(2),
        "demo_shape_with: n must be even and at least 2, got {n}"
    );
    // Fine table of the centre line: position and cumulative ring count.
    let steps = 20_000usize;
    let ds = Hook::LENGTH / steps as f64;
    let mut pos = Vec::with_capacity(steps + 1);
    let mut rings = Vec::with_capacity(steps + 1);
    let mut c = DVec3::ZERO;
    let mut k = 0.0;
    let ring_density = |s: f64| 2.0 * n as f64 / PI / Hook::radius(s);
    pos.push(c);
    rings.push(k);
    for i in 0..steps {
        let (s0, sm, s1) = (i as f64 * ds, (i as f64 + 0.5) * ds, (i + 1) as f64 * ds);
        // Simpson's rule for both integrals.
        let dir = |s: f64| {
            let t = Hook::heading(s);
            DVec3::new(t.cos(), t.sin(), 0.0)
        };
        c += (dir(s0) + 4.0 * dir(sm) + dir(s1)) * (ds / 6.0);
        k += (ring_density(s0) + 4.0 * ring_density(sm) + ring_density(s1)) * (ds / 6.0);
        pos.push(c);
        rings.push(k);
    }
    let ring_count = rings[steps].round().max(1.0) as u32;
    let scale = rings[steps] / ring_count as f64;
    // Arclength of ring j: invert the cumulative ring count.
    let ring_s: Vec<f64> = (0..=ring_count)
        .map(|j| {
            let target = j as f64 * scale;
            let i = rings.partition_point(|&r| r < target).clamp(1, steps);
            let (r0, r1) = (rings[i - 1], rings[i]);
            let f = if r1 > r0 {
                ((target - r0) / (r1 - r0)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (i as f64 - 1.0 + f) * ds
        })
        .collect();
    let centre = |s: f64| {
        let x = (s / ds).clamp(0.0, steps as f64);
        let i = (x.floor() as usize).min(steps - 1);
        let f = x - i as f64;
        pos[i] * (1.0 - f) + pos[i + 1] * f
    };

    let half = n / 2;
    let dims = [n, n, n + ring_count];
    let map = |l: [u32; 3]| -> DVec3 {
        let u = 2.0 * l[0] as f64 / n as f64 - 1.0;
        let v = 2.0 * l[1] as f64 / n as f64 - 1.0;
        let (w, s) = if l[2] <= half {
            (2.0 * (l[2] as f64 - half as f64) / n as f64, 0.0)
        } else if l[2] >= half + ring_count {
            (
                2.0 * (l[2] - half - ring_count) as f64 / n as f64,
                Hook::LENGTH,
            )
        } else {
            (0.0, ring_s[(l[2] - half) as usize])
        };
        let th = Hook::heading(s);
        let t = DVec3::new(th.cos(), th.sin(), 0.0);
        let n1 = DVec3::new(-th.sin(), th.cos(), 0.0);
        let n2 = DVec3::Z;
        let d =
            (n1 * (u * FRAC_PI_4).tan() + n2 * (v * FRAC_PI_4).tan() + t * (w * FRAC_PI_4).tan())
                .normalize();
        centre(s) + d * Hook::radius(s)
    };

    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut vertex = |l: [u32; 3], positions: &mut Vec<DVec3>| -> u32 {
        *index.entry(l).or_insert_with(|| {
            positions.push(map(l));
            (positions.len() - 1) as u32
        })
    };
    let mut faces = Vec::new();
    for a in 0..3 {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        for side in [0, dims[a]] {
            for ib in 0..dims[b] {
                for ic in 0..dims[c] {
                    let lat = |db: u32, dc: u32| {
                        let mut l = [0u32; 3];
                        l[a] = side;
                        l[b] = ib + db;
                        l[c] = ic + dc;
                        l
                    };
                    // e_b × e_c = e_a: counter-clockwise seen from +a.
                    let mut q = [lat(0, 0), lat(1, 0), lat(1, 1), lat(0, 1)];
                    if side == 0 {
                        q.reverse();
                    }
                    let q = q.map(|l| vertex(l, &mut positions));
                    let p = q.map(|i| positions[i as usize]);
                    if (p[0] - p[2]).length_squared() <= (p[1] - p[3]).length_squared() {
                        faces.push([q[0], q[1], q[2]]);
                        faces.push([q[0], q[2], q[3]]);
                    } else {
                        faces.push([q[0], q[1], q[3]]);
                        faces.push([q[1], q[2], q[3]]);
                    }
                }
            }
        }
    }
    TriMesh::new(positions, faces)
}

/// A coiled tube: a closed genus-0 mesh that winds `turns` times around the z axis (a helix
/// of radius 1 and pitch 0.94, tube radius 0.12, flat caps fanned from the centre of each end).
/// `around` vertices per ring, `rings` rings along the coil. A long tube (length ≈ 6.3 ×
/// `turns`, about 8 circumferences per turn) that is far from star-shaped: its sphere map
/// is far from isometric (at 3 turns, 24 × 380: spherical over surface area share from
/// 6e-3 to 30 per face).
pub fn coil(turns: f64, around: u32, rings: u32) -> TriMesh {
    assert!(
        around >= 3 && rings >= 2,
        "coil: at least 3 around and 2 rings"
    );
    let (radius, pitch, tube) = (1.0, 0.15, 0.12);
    let end = 2.0 * PI * turns;
    let mut positions = Vec::with_capacity((around * rings + 2) as usize);
    for i in 0..rings {
        let t = end * f64::from(i) / f64::from(rings - 1);
        let (s, c) = t.sin_cos();
        let centre = DVec3::new(radius * c, radius * s, pitch * t);
        let tangent = DVec3::new(-radius * s, radius * c, pitch).normalize();
        let normal = DVec3::new(-c, -s, 0.0);
        let binormal = tangent.cross(normal);
        for j in 0..around {
            let (sa, ca) = (2.0 * PI * f64::from(j) / f64::from(around)).sin_cos();
            positions.push(centre + tube * (ca * normal + sa * binormal));
        }
    }
    let (first, last) = (positions.len() as u32, positions.len() as u32 + 1);
    positions.push(DVec3::new(radius, 0.0, 0.0));
    let (s, c) = end.sin_cos();
    positions.push(DVec3::new(radius * c, radius * s, pitch * end));
    let mut faces = Vec::with_capacity((2 * around * rings) as usize);
    for i in 0..rings - 1 {
        for j in 0..around {
            let (a, b) = (i * around + j, i * around + (j + 1) % around);
            faces.push([a, a + around, b + around]);
            faces.push([a, b + around, b]);
        }
    }
    let top = (rings - 1) * around;
    for j in 0..around {
        faces.push([first, j, (j + 1) % around]);
        faces.push([last, top + (j + 1) % around, top + j]);
    }
    let mut m = TriMesh::new(positions, faces);
    if m.signed_volume() < 0.0 {
        m.faces.iter_mut().for_each(|f| f.swap(1, 2));
    }
    m
}

/// A cylinder as CAD programs export it: radius 1, `height`, `segments` vertices on each rim
/// and no others, each side quad split in two, and each flat cap fanned from one rim vertex,
/// so that its triangles are slivers down to an angle of 180° / `segments`; the sides are
/// right triangles with legs 2 sin(π / `segments`) and `height` (at 256 segments and height 3:
/// 1,020 faces, the caps' smallest angle 0.70°, the sides' 0.47°).
pub fn cad_cylinder(segments: u32, height: f64) -> TriMesh {
    assert!(segments >= 3, "cad_cylinder: at least 3 segments");
    let n = segments;
    let mut positions = Vec::with_capacity(2 * n as usize);
    for z in [0.0, height] {
        for i in 0..n {
            let (s, c) = (2.0 * PI * f64::from(i) / f64::from(n)).sin_cos();
            positions.push(DVec3::new(c, s, z));
        }
    }
    let mut faces = Vec::with_capacity(4 * n as usize - 4);
    for i in 0..n {
        let j = (i + 1) % n;
        faces.push([i, j, n + j]);
        faces.push([i, n + j, n + i]);
    }
    for i in 1..n - 1 {
        faces.push([0, i + 1, i]);
        faces.push([n, n + i, n + i + 1]);
    }
    TriMesh::new(positions, faces)
}

/// Area-weighted centroid of the surface.
pub fn surface_centroid(mesh: &TriMesh) -> DVec3 {
    let mut sum = DVec3::ZERO;
    let mut area = 0.0;
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.corners(f);
        let w = mesh.face_area(f);
        sum += (a + b + c) * (w / 3.0);
        area += w;
    }
    sum / area
}

/// Whether the closed, outward-oriented mesh is star-shaped from `centre`, i.e. `centre` lies
/// strictly inside every face's supporting half-space (the kernel of the polyhedron). Exactly
/// then every ray from `centre` meets the surface once and radial projection onto a sphere
/// around `centre` is a bijection.
pub fn is_star_shaped_from(mesh: &TriMesh, centre: DVec3) -> bool {
    (0..mesh.faces.len()).into_par_iter().all(|f| {
        let [a, _, _] = mesh.corners(f);
        mesh.face_normal_scaled(f).dot(a - centre) > 0.0
    })
}

/// Ray–triangle intersection (Möller–Trumbore): the ray parameter, if the ray `o + t·d` with
/// `t > 0` meets the closed triangle.
pub fn ray_triangle(o: DVec3, d: DVec3, [a, b, c]: [DVec3; 3]) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - a;
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    (t > 0.0).then_some(t)
}

/// The largest number of distinct surface crossings over up to `rays` rays from `centre`, each
/// aimed at the centroid of a face (faces picked evenly over the face list). Hits closer than
/// 1e-9·diagonal along a ray (a ray through a shared edge or vertex) count once. For a mesh
/// that is star-shaped from `centre` this is 1; anything above 1 means radial projection from
/// `centre` folds.
pub fn max_radial_crossings(mesh: &TriMesh, centre: DVec3, rays: usize) -> usize {
    let nf = mesh.faces.len();
    if nf == 0 || rays == 0 {
        return 0;
    }
    let tris: Vec<[DVec3; 3]> = (0..nf).map(|f| mesh.corners(f)).collect();
    let tol = 1e-9 * mesh.diagonal();
    let picks = rays.min(nf);
    (0..picks)
        .into_par_iter()
        .map(|k| {
            let [a, b, c] = tris[k * nf / picks];
            let d = ((a + b + c) / 3.0 - centre).normalize();
            let mut ts: Vec<f64> = tris
                .iter()
                .filter_map(|&t| ray_triangle(centre, d, t))
                .collect();
            ts.sort_by(|x, y| x.total_cmp(y));
            ts.dedup_by(|x, y| (*x - *y).abs() <= tol);
            ts.len()
        })
        .max()
        .unwrap_or(0)
}
