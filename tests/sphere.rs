//! Tests of the sphere parameterization: generated shapes and the real developer meshes.
//!
//! Real meshes are read from `$SHRINKWRAP_MESHES` or `../shared/meshes` (relative to the crate);
//! the tests skip them with a message when the folder is absent.

use glam::DVec3;
mod common;

use shrinkwrap::TriMesh;
use shrinkwrap::mesh::{io::read_mesh, validate::validate};
use shrinkwrap::sphere::{count_flips, parameterize, spherical_areas};
use std::collections::HashMap;
use std::time::Instant;

// ---- checks ------------------------------------------------------------------------------

/// Parameterize and check everything; returns the seconds taken.
fn check(name: &str, mesh: &TriMesh) -> f64 {
    let t = Instant::now();
    let map = parameterize(mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
    let secs = t.elapsed().as_secs_f64();
    let d = &map.distortion;
    eprintln!(
        "{name:>18}: V {:>6} F {:>6}  {secs:6.2} s  flips {}  area ratio min {:.2e} p1 {:.3} median {:.3} p99 {:.3} max {:.2}",
        mesh.positions.len(),
        mesh.faces.len(),
        map.flips,
        d.area_ratio_min,
        d.area_ratio_p1,
        d.area_ratio_median,
        d.area_ratio_p99,
        d.area_ratio_max
    );
    let p = &map.points;
    assert_eq!(p.len(), mesh.positions.len(), "{name}: point count");
    assert_eq!(map.flips, 0, "{name}: flips");
    assert_eq!(count_flips(p, &mesh.faces), 0, "{name}: recount flips");
    for (v, x) in p.iter().enumerate() {
        assert!(
            (x.length() - 1.0).abs() < 1e-9,
            "{name}: point {v} not unit: {x:?}"
        );
    }
    let total: f64 = spherical_areas(p, &mesh.faces).iter().sum();
    let four_pi = 4.0 * std::f64::consts::PI;
    assert!(
        (total - four_pi).abs() < 1e-6,
        "{name}: area sum {total} != 4 pi"
    );
    // each vertex's ring winds exactly once around it
    let mut wind2 = vec![0.0f64; p.len()];
    for &[a, b, c] in &mesh.faces {
        for (x, y, z) in [(a, b, c), (b, c, a), (c, a, b)] {
            let (px, py, pz) = (p[x as usize], p[y as usize], p[z as usize]);
            let ty = py - px * px.dot(py);
            let tz = pz - px * px.dot(pz);
            wind2[x as usize] += px.dot(ty.cross(tz)).atan2(ty.dot(tz));
        }
    }
    for (v, w) in wind2.iter().enumerate() {
        assert!(
            (w - std::f64::consts::TAU).abs() < 1e-6,
            "{name}: ring of vertex {v} winds {} times",
            w / std::f64::consts::TAU
        );
    }
    secs
}

// ---- generated shapes --------------------------------------------------------------------

fn icosphere(levels: u32) -> TriMesh {
    shrinkwrap::shapes::icosphere(levels)
}

fn subdivided_cube(k: i32) -> TriMesh {
    let mut index: HashMap<(i32, i32, i32), u32> = HashMap::new();
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    let mut id = |p: (i32, i32, i32), pos: &mut Vec<DVec3>| {
        *index.entry(p).or_insert_with(|| {
            pos.push(DVec3::new(p.0 as f64, p.1 as f64, p.2 as f64) / k as f64 - 0.5);
            (pos.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        for side in [0, k] {
            for i in 0..k {
                for j in 0..k {
                    let pt = |a: i32, b: i32| match axis {
                        0 => (side, a, b),
                        1 => (a, side, b),
                        _ => (a, b, side),
                    };
                    let q = [pt(i, j), pt(i + 1, j), pt(i + 1, j + 1), pt(i, j + 1)]
                        .map(|p| id(p, &mut pos));
                    for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                        let [a, b, c] = tri.map(|v| pos[v as usize]);
                        let n = (b - a).cross(c - a);
                        if n.dot(a + b + c) > 0.0 {
                            faces.push(tri);
                        } else {
                            faces.push([tri[0], tri[2], tri[1]]);
                        }
                    }
                }
            }
        }
    }
    TriMesh::new(pos, faces)
}

#[test]
fn tetrahedron_and_octahedron() {
    let s = 1.0 / 3f64.sqrt();
    let tet = TriMesh::new(
        vec![
            DVec3::new(s, s, s),
            DVec3::new(s, -s, -s),
            DVec3::new(-s, s, -s),
            DVec3::new(-s, -s, s),
        ],
        vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    );
    assert!(tet.signed_volume() > 0.0);
    check("tetrahedron", &tet);
    let oct = TriMesh::new(
        vec![
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ],
        vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ],
    );
    assert!(oct.signed_volume() > 0.0);
    check("octahedron", &oct);
}

#[test]
fn icosphere_maps() {
    check("icosphere(4)", &icosphere(4));
}

#[test]
fn elongated_ellipsoid() {
    let mut m = icosphere(4);
    for p in &mut m.positions {
        p.z *= 20.0;
    }
    check("ellipsoid 1:1:20", &m);
}

/// Ellipsoids of many proportions and resolutions (`shapes::ellipsoid`). One of them (1, 0.1,
/// 0.1 at 5 subdivisions) failed before `embed::positive` refused edges under 1e-12: an early
/// split's ring centroid fell on a ring vertex, 2.5e-16 away, and passed the orientation test
/// by chance; a later split next to it found no valid position.
#[test]
fn ellipsoids_of_many_proportions() {
    for (axes, k) in [
        (DVec3::new(1.0, 0.1, 0.1), 5),
        (DVec3::new(1.0, 0.1, 0.1), 4),
        (DVec3::new(1.0, 0.2, 0.05), 5),
        (DVec3::new(1.0, 1.0, 0.05), 5),
        (DVec3::new(1.0, 0.05, 0.05), 4),
    ] {
        let m = shrinkwrap::shapes::ellipsoid(axes, k);
        check(&format!("ellipsoid {axes} k{k}"), &m);
    }
}

#[test]
fn dumbbell() {
    let mut m = icosphere(5);
    for p in &mut m.positions {
        let g = 0.03 + 0.97 * (4.0 * p.z * p.z).min(1.0);
        *p = DVec3::new(p.x * g, p.y * g, 2.0 * p.z);
    }
    check("dumbbell", &m);
}

#[test]
fn thin_finger() {
    let mut m = icosphere(5);
    let t0 = 0.25f64;
    let len = 3.0;
    for p in &mut m.positions {
        let theta = p.z.clamp(-1.0, 1.0).acos();
        if theta < t0 {
            let s = theta / t0;
            let xy = DVec3::new(p.x, p.y, 0.0).normalize_or_zero();
            let radial = t0.sin() * s * (0.05 + 0.95 * s.powi(8));
            let z = t0.cos() + len * (1.0 - s);
            *p = xy * radial + DVec3::Z * z;
        }
    }
    assert!(m.signed_volume() > 0.0);
    check("thin finger", &m);
}

#[test]
fn cube() {
    check("cube 12x12", &subdivided_cube(12));
}

/// A bipyramid over a regular n-gon: two vertices of valence n.
fn bipyramid(n: usize, height: f64) -> TriMesh {
    let mut pos = vec![DVec3::Z * height, -DVec3::Z * height];
    let mut faces = Vec::new();
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        pos.push(DVec3::new(a.cos(), a.sin(), 0.0));
        let (b, c) = (2 + i as u32, 2 + ((i + 1) % n) as u32);
        faces.push([0, b, c]);
        faces.push([1, c, b]);
    }
    TriMesh::new(pos, faces)
}

#[test]
fn high_valence_bipyramids() {
    check("bipyramid(200)", &bipyramid(200, 1.0));
    check("flat bipyramid(64)", &bipyramid(64, 0.01));
    check("needle bipyramid(64)", &bipyramid(64, 50.0));
}

#[test]
fn noisy_sphere() {
    let mut m = icosphere(4);
    let mut state = 12345u64;
    for p in &mut m.positions {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let r = (state >> 11) as f64 / (1u64 << 53) as f64;
        *p *= 1.0 + 0.3 * r;
    }
    check("noisy icosphere", &m);
}

// ---- real meshes -------------------------------------------------------------------------

/// A real mesh through the library's reader and validation (which flips horse.ply outward).
fn load(name: &str) -> Option<TriMesh> {
    let path = common::meshes_dir()?.join(name);
    let (m, _) = validate(read_mesh(&path).unwrap().mesh).unwrap();
    assert!(m.signed_volume() > 0.0, "{name}: faces point inward");
    assert_eq!(m.euler_characteristic(), 2, "{name}: not genus 0");
    Some(m)
}

fn real(name: &str) {
    if let Some(m) = load(name) {
        check(name, &m);
    }
}

#[test]
fn real_knight() {
    real("decimated-knight.off");
}

#[test]
fn real_spot() {
    real("spot.obj");
}

#[test]
fn real_fandisk() {
    real("fandisk.off");
}

#[test]
fn real_hammer() {
    real("hammer.obj");
}

#[test]
fn real_armadillo() {
    real("armadillo.obj");
}

#[test]
fn real_horse() {
    real("horse.ply");
}

#[test]
fn real_scorpion() {
    real("scorpion.obj");
}

#[test]
fn real_igea() {
    real("igea.ply");
}

#[test]
fn deterministic() {
    let m = icosphere(3);
    let a = parameterize(&m).unwrap().points;
    let b = parameterize(&m).unwrap().points;
    assert_eq!(a, b);
}

#[test]
fn extreme_shapes() {
    let mut m = icosphere(4);
    for p in &mut m.positions {
        p.z *= 1000.0;
    }
    check("ellipsoid 1:1:1000", &m);
    let mut m = icosphere(4);
    for p in &mut m.positions {
        p.x *= 1e-3;
    }
    check("disc 1e-3:1:1", &m);
    let mut m = icosphere(5);
    let t0 = 0.2f64;
    for p in &mut m.positions {
        let theta = p.z.clamp(-1.0, 1.0).acos();
        if theta < t0 {
            let s = theta / t0;
            let xy = DVec3::new(p.x, p.y, 0.0).normalize_or_zero();
            let radial = t0.sin() * s * (0.002 + 0.998 * s.powi(12));
            *p = xy * radial + DVec3::Z * (t0.cos() + 30.0 * (1.0 - s));
        }
    }
    check("needle finger", &m);
}

/// A long coiled tube (3 turns, length about 25 circumferences): the map is far from
/// isometric (area ratios from about 6e-3 to 30), and must still be one-to-one.
#[test]
fn coiled_tube() {
    check("coil 3 turns", &shrinkwrap::shapes::coil(3.0, 24, 380));
}

/// One midpoint 1-to-4 split of igea: about 1.07 M faces (run with `--ignored`).
#[test]
#[ignore]
fn real_igea_subdivided() {
    let Some(m) = load("igea.ply") else { return };
    let mut pos = m.positions.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let mut faces = Vec::with_capacity(m.faces.len() * 4);
    for &[a, b, c] in &m.faces {
        let mut e = |x: u32, y: u32| {
            *mid.entry((x.min(y), x.max(y))).or_insert_with(|| {
                pos.push((pos[x as usize] + pos[y as usize]) * 0.5);
                (pos.len() - 1) as u32
            })
        };
        let (ab, bc, ca) = (e(a, b), e(b, c), e(c, a));
        faces.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    check("igea x4", &TriMesh::new(pos, faces));
}
