//! Invariants of the shapes built in code.

use glam::{DVec3, Vec3A};
use rayon::prelude::*;
use shrinkwrap::TriMesh;
use shrinkwrap::metrics::angle_stats;
use shrinkwrap::shapes::{
    cad_cylinder, coil, demo_shape, ellipsoid, icosahedron, icosphere, is_star_shaped_from,
    max_radial_crossings, surface_centroid,
};
use std::collections::HashMap;

/// Closed (each undirected edge has two faces), consistently oriented (each directed edge
/// once), V − E + F = 2, outward, no degenerate face, no unreferenced vertex.
fn check_closed_genus0_outward(name: &str, m: &TriMesh) {
    let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
    for f in &m.faces {
        for k in 0..3 {
            *directed.entry((f[k], f[(k + 1) % 3])).or_default() += 1;
        }
    }
    assert!(
        directed.values().all(|&c| c == 1),
        "{name}: a directed edge appears twice"
    );
    for &(a, b) in directed.keys() {
        assert!(
            directed.contains_key(&(b, a)),
            "{name}: boundary edge ({a}, {b})"
        );
    }
    let mut used = vec![false; m.positions.len()];
    m.faces
        .iter()
        .flatten()
        .for_each(|&v| used[v as usize] = true);
    assert!(used.iter().all(|&u| u), "{name}: unreferenced vertex");
    assert_eq!(m.euler_characteristic(), 2, "{name}: V - E + F");
    assert!(m.signed_volume() > 0.0, "{name}: not outward");
    let d2 = m.diagonal() * m.diagonal();
    for f in 0..m.faces.len() {
        assert!(m.face_area(f) > 1e-10 * d2, "{name}: degenerate face {f}");
        let [a, b, c] = m.faces[f];
        assert!(
            a != b && b != c && c != a,
            "{name}: repeated vertex in face {f}"
        );
    }
}

#[test]
fn icosahedron_is_regular_closed_and_outward() {
    let m = icosahedron();
    assert_eq!((m.positions.len(), m.faces.len()), (12, 20));
    check_closed_genus0_outward("icosahedron", &m);
    for p in &m.positions {
        assert!((p.length() - 1.0).abs() < 1e-14);
    }
    // Every face normal points away from the origin.
    for f in 0..20 {
        let [a, _, _] = m.corners(f);
        assert!(m.face_normal_scaled(f).dot(a) > 0.0);
    }
    let s = angle_stats(&m);
    assert!(
        (s.min_deg - 60.0).abs() < 1e-9 && (s.max_deg - 60.0).abs() < 1e-9,
        "{s:?}"
    );
}

#[test]
fn icospheres_and_ellipsoids_are_closed_genus0_outward() {
    for k in 0..=5 {
        let m = icosphere(k);
        assert_eq!(m.faces.len(), 20 * 4usize.pow(k));
        assert_eq!(m.positions.len(), 10 * 4usize.pow(k) + 2);
        check_closed_genus0_outward(&format!("icosphere({k})"), &m);
        assert!(m.positions.iter().all(|p| (p.length() - 1.0).abs() < 1e-14));
        assert!(is_star_shaped_from(&m, DVec3::ZERO));
    }
    let axes = DVec3::new(2.0, 1.0, 0.5);
    let e = ellipsoid(axes, 4);
    check_closed_genus0_outward("ellipsoid", &e);
    for p in &e.positions {
        assert!(((*p / axes).length() - 1.0).abs() < 1e-14);
    }
    let vol = 4.0 / 3.0 * std::f64::consts::PI * axes.x * axes.y * axes.z;
    assert!((e.signed_volume() - vol).abs() < 0.01 * vol);
    assert!(is_star_shaped_from(&e, DVec3::ZERO));
    assert_eq!(max_radial_crossings(&e, DVec3::ZERO, 500), 1);
}

#[test]
fn demo_shape_is_closed_genus0_outward_and_well_shaped() {
    let m = demo_shape();
    eprintln!(
        "demo shape: {} vertices, {} faces",
        m.positions.len(),
        m.faces.len()
    );
    assert!(
        (10_000..=30_000).contains(&m.faces.len()),
        "{} faces",
        m.faces.len()
    );
    check_closed_genus0_outward("demo", &m);
    let s = angle_stats(&m);
    eprintln!("demo shape angles: {s:?}");
    assert!(s.min_deg > 15.0, "{s:?}");
    assert!(s.max_deg < 120.0, "{s:?}");
    assert_eq!(s.below_5deg, 0);
}

#[test]
fn demo_shape_is_not_star_shaped() {
    let m = demo_shape();
    let (lo, hi) = m.bounds();
    for (what, c) in [
        ("centroid", surface_centroid(&m)),
        ("bbox centre", 0.5 * (lo + hi)),
    ] {
        assert!(!is_star_shaped_from(&m, c), "star-shaped from its {what}");
        let crossings = max_radial_crossings(&m, c, 2000);
        eprintln!("demo shape: max crossings from {what} {c}: {crossings}");
        assert!(crossings >= 2, "from its {what}: {crossings} crossings");
    }
    // No vertex works as a centre either (a necessary condition for the kernel being empty
    // is checked on a spread of candidate points).
    for v in (0..m.positions.len()).step_by(97) {
        assert!(!is_star_shaped_from(&m, m.positions[v] * 0.999));
    }
}

// --- self-intersection check -------------------------------------------------------------

/// Segment p–q against triangle (Möller–Trumbore with t ∈ [0, 1]).
fn segment_hits_triangle(p: DVec3, q: DVec3, [a, b, c]: [DVec3; 3]) -> bool {
    let d = q - p;
    let e1 = b - a;
    let e2 = c - a;
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() <= 1e-12 * d.length() * e1.length() * e2.length() {
        // Parallel to the triangle's plane (up to rounding): no transversal crossing. An edge
        // lying in the other triangle's plane is left to the other edges' tests.
        return false;
    }
    let inv = 1.0 / det;
    let tv = p - a;
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = e2.dot(qv) * inv;
    (0.0..=1.0).contains(&t)
}

/// Signed distances of `t`'s corners to the plane of `s`.
fn plane_dists(s: [DVec3; 3], t: [DVec3; 3]) -> [f64; 3] {
    let n = (s[1] - s[0]).cross(s[2] - s[0]).normalize();
    t.map(|p| n.dot(p - s[0]))
}

/// Strict 2D test: do the closed triangles overlap with positive area or cross (projected to
/// the plane of their dominant normal axis)? Used only for (nearly) coplanar pairs.
fn coplanar_overlap(s: [DVec3; 3], t: [DVec3; 3], eps: f64) -> bool {
    let n = (s[1] - s[0]).cross(s[2] - s[0]).abs();
    let drop = if n.x >= n.y && n.x >= n.z {
        0
    } else if n.y >= n.z {
        1
    } else {
        2
    };
    let p2 = |p: DVec3| {
        let a = p.to_array();
        let (i, j) = match drop {
            0 => (1, 2),
            1 => (2, 0),
            _ => (0, 1),
        };
        glam::DVec2::new(a[i], a[j])
    };
    let (s, t) = (s.map(p2), t.map(p2));
    let orient = |a: glam::DVec2, b: glam::DVec2, c: glam::DVec2| (b - a).perp_dot(c - a);
    // Proper edge crossings.
    for i in 0..3 {
        for j in 0..3 {
            let (a, b, c, d) = (s[i], s[(i + 1) % 3], t[j], t[(j + 1) % 3]);
            let (o1, o2) = (orient(a, b, c), orient(a, b, d));
            let (o3, o4) = (orient(c, d, a), orient(c, d, b));
            if o1 * o2 < -eps && o3 * o4 < -eps {
                return true;
            }
        }
    }
    // A corner strictly inside the other triangle.
    let inside = |p: glam::DVec2, tri: [glam::DVec2; 3]| {
        let o = [
            orient(tri[0], tri[1], p),
            orient(tri[1], tri[2], p),
            orient(tri[2], tri[0], p),
        ];
        o.iter().all(|&x| x > eps) || o.iter().all(|&x| x < -eps)
    };
    s.iter().any(|&p| inside(p, t)) || t.iter().any(|&p| inside(p, s))
}

fn triangles_intersect(s: [DVec3; 3], t: [DVec3; 3], eps: f64) -> bool {
    let dt = plane_dists(s, t);
    let ds = plane_dists(t, s);
    let separated = |d: [f64; 3]| d.iter().all(|&x| x > eps) || d.iter().all(|&x| x < -eps);
    if separated(dt) || separated(ds) {
        return false;
    }
    if dt.iter().all(|x| x.abs() <= eps) || ds.iter().all(|x| x.abs() <= eps) {
        return coplanar_overlap(s, t, eps * eps);
    }
    (0..3).any(|k| segment_hits_triangle(s[k], s[(k + 1) % 3], t))
        || (0..3).any(|k| segment_hits_triangle(t[k], t[(k + 1) % 3], s))
}

/// Pairs of faces that share no vertex and intersect, found through an obvhs BVH over the
/// faces' boxes (padded outward).
fn self_intersections(m: &TriMesh) -> Vec<(usize, usize)> {
    let pad = 1e-9 * m.diagonal();
    let eps = 1e-12 * m.diagonal();
    let boxes: Vec<(DVec3, DVec3)> = (0..m.faces.len())
        .map(|f| {
            let [a, b, c] = m.corners(f);
            (a.min(b).min(c) - pad, a.max(b).max(c) + pad)
        })
        .collect();
    let aabbs: Vec<obvhs::aabb::Aabb> = boxes
        .iter()
        .map(|(lo, hi)| obvhs::aabb::Aabb {
            min: Vec3A::new(lo.x as f32, lo.y as f32, lo.z as f32) - 1e-5,
            max: Vec3A::new(hi.x as f32, hi.y as f32, hi.z as f32) + 1e-5,
        })
        .collect();
    let bvh = obvhs::bvh2::builder::build_bvh2(
        &aabbs,
        obvhs::BvhBuildParams::medium_build(),
        &mut Default::default(),
    );
    (0..m.faces.len())
        .into_par_iter()
        .flat_map_iter(|f| {
            let a = &aabbs[f];
            let mut out = Vec::new();
            let mut stack = vec![0u32];
            while let Some(ni) = stack.pop() {
                let node = &bvh.nodes[ni as usize];
                let nb = &node.aabb;
                if nb.min.cmpgt(a.max).any() || nb.max.cmplt(a.min).any() {
                    continue;
                }
                if node.prim_count == 0 {
                    stack.push(node.first_index);
                    stack.push(node.first_index + 1);
                    continue;
                }
                let s = node.first_index as usize;
                for &g in &bvh.primitive_indices[s..s + node.prim_count as usize] {
                    let g = g as usize;
                    if g <= f {
                        continue;
                    }
                    let (fv, gv) = (m.faces[f], m.faces[g]);
                    if fv.iter().any(|v| gv.contains(v)) {
                        continue;
                    }
                    if triangles_intersect(m.corners(f), m.corners(g), eps) {
                        out.push((f, g));
                    }
                }
            }
            out
        })
        .collect()
}

#[test]
fn self_intersection_check_finds_a_crossing() {
    // Two icospheres overlapping: the union mesh intersects itself.
    let a = icosphere(2);
    let mut b = icosphere(2);
    let off = a.positions.len() as u32;
    let mut m = a.clone();
    m.positions.extend(
        b.positions
            .iter_mut()
            .map(|p| *p + DVec3::new(1.0, 0.1, 0.05)),
    );
    m.faces.extend(b.faces.iter().map(|f| f.map(|v| v + off)));
    assert!(!self_intersections(&m).is_empty());
    assert!(self_intersections(&a).is_empty());
}

#[test]
fn demo_shape_does_not_self_intersect() {
    let m = demo_shape();
    let hits = self_intersections(&m);
    assert!(
        hits.is_empty(),
        "{} intersecting face pairs, e.g. {:?}",
        hits.len(),
        &hits[..hits.len().min(5)]
    );
}

#[test]
fn coil_is_closed_genus0_outward_not_star_shaped_and_does_not_self_intersect() {
    for (turns, around, rings) in [(3.0, 24, 380), (1.5, 8, 40)] {
        let m = coil(turns, around, rings);
        let name = format!("coil {turns} turns");
        assert_eq!(m.faces.len(), (2 * around * rings) as usize, "{name}");
        check_closed_genus0_outward(&name, &m);
        let (lo, hi) = m.bounds();
        for c in [surface_centroid(&m), 0.5 * (lo + hi)] {
            assert!(!is_star_shaped_from(&m, c), "{name}: star-shaped from {c}");
            assert!(max_radial_crossings(&m, c, 2000) >= 2, "{name}");
        }
        let hits = self_intersections(&m);
        assert!(hits.is_empty(), "{name}: {} intersecting pairs", hits.len());
    }
}

/// The CAD cylinder is closed, genus 0 and outward, its smallest angle is the one its cap fans
/// or its sides give, and it encloses the prism's volume (the rim polygon's area × height).
#[test]
fn cad_cylinder_is_closed_outward_with_sliver_caps() {
    for (segments, height) in [(256, 3.0), (7, 0.5)] {
        let m = cad_cylinder(segments, height);
        let name = format!("cad cylinder {segments}");
        assert_eq!(m.faces.len(), 4 * segments as usize - 4, "{name}");
        check_closed_genus0_outward(&name, &m);
        // The cap's fan has the inscribed angle π / n at the rim vertex it starts from; the
        // sides are right triangles with legs 2 sin(π / n) and the height.
        let n = f64::from(segments);
        let cap = 180.0 / n;
        let side = (2.0 * (std::f64::consts::PI / n).sin() / height)
            .atan()
            .to_degrees();
        let smallest = angle_stats(&m).min_deg;
        assert!(
            (smallest - cap.min(side)).abs() < 1e-6,
            "{name}: smallest angle {smallest}, expected {}",
            cap.min(side)
        );
        let polygon = 0.5 * segments as f64 * (2.0 * std::f64::consts::PI / segments as f64).sin();
        assert!(
            (m.signed_volume() - polygon * height).abs() < 1e-9 * polygon * height,
            "{name}: volume {} against {}",
            m.signed_volume(),
            polygon * height
        );
    }
}
