//! Tests of the sphere parameterization: generated shapes and the real developer meshes.
//!
//! Real meshes are read from `$SHRINKWRAP_MESHES` or `../shared/meshes` (relative to the crate);
//! the tests skip them with a message when the folder is absent.

use glam::DVec3;
use shrinkwrap::TriMesh;
use shrinkwrap::sphere::{count_flips, parameterize, spherical_areas};
use std::collections::HashMap;
use std::path::PathBuf;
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

fn icosphere(levels: usize) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pos: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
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
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut nf = Vec::with_capacity(faces.len() * 4);
        for &[a, b, c] in &faces {
            let mut m = |x: u32, y: u32| {
                *mid.entry((x.min(y), x.max(y))).or_insert_with(|| {
                    pos.push(((pos[x as usize] + pos[y as usize]) * 0.5).normalize());
                    (pos.len() - 1) as u32
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            nf.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = nf;
    }
    let m = TriMesh::new(pos, faces);
    assert!(m.signed_volume() > 0.0);
    m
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

fn mesh_dir() -> Option<PathBuf> {
    let d = std::env::var_os("SHRINKWRAP_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes"));
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!(
            "mesh folder {} absent: skipping the real-mesh tests",
            d.display()
        );
        None
    }
}

fn read_obj(text: &str) -> TriMesh {
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|s| s.parse().unwrap()).collect();
                pos.push(DVec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<u32> = it
                    .map(|s| s.split('/').next().unwrap().parse::<i64>().unwrap())
                    .map(|i| if i < 0 { pos.len() as i64 + i } else { i - 1 } as u32)
                    .collect();
                for k in 1..idx.len() - 1 {
                    faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    TriMesh::new(pos, faces)
}

fn read_off(text: &str) -> TriMesh {
    let mut tok = text
        .lines()
        .map(|l| l.split('#').next().unwrap())
        .flat_map(|l| l.split_whitespace());
    assert_eq!(tok.next(), Some("OFF"));
    let nv: usize = tok.next().unwrap().parse().unwrap();
    let nf: usize = tok.next().unwrap().parse().unwrap();
    let _ne = tok.next();
    let mut num = || tok.next().unwrap().parse::<f64>().unwrap();
    let pos = (0..nv).map(|_| DVec3::new(num(), num(), num())).collect();
    let mut faces = Vec::new();
    for _ in 0..nf {
        let k = num() as usize;
        let idx: Vec<u32> = (0..k).map(|_| num() as u32).collect();
        for j in 1..k - 1 {
            faces.push([idx[0], idx[j], idx[j + 1]]);
        }
    }
    TriMesh::new(pos, faces)
}

/// Binary little-endian PLY with float vertex properties and either a `face` list (uchar/int)
/// or a `tristrips` list (int/int, -1 between strips).
fn read_ply(bytes: &[u8]) -> TriMesh {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    let mut nv = 0;
    let mut nprops = 0;
    let mut nelem_list = 0;
    let mut list_kind = "";
    let mut current = "";
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["element", "vertex", n] => {
                nv = n.parse().unwrap();
                current = "vertex";
            }
            ["element", kind, n] => {
                nelem_list = n.parse().unwrap();
                list_kind = if *kind == "face" { "face" } else { "tristrips" };
                current = "list";
            }
            ["property", "float", _] if current == "vertex" => nprops += 1,
            _ => {}
        }
    }
    let f32_at = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let i32_at = |o: usize| i32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let mut o = end;
    let mut pos = Vec::with_capacity(nv);
    for _ in 0..nv {
        pos.push(DVec3::new(
            f32_at(o) as f64,
            f32_at(o + 4) as f64,
            f32_at(o + 8) as f64,
        ));
        o += 4 * nprops;
    }
    let mut faces = Vec::new();
    for _ in 0..nelem_list {
        if list_kind == "face" {
            let k = bytes[o] as usize;
            o += 1;
            let idx: Vec<u32> = (0..k).map(|j| i32_at(o + 4 * j) as u32).collect();
            o += 4 * k;
            for j in 1..k - 1 {
                faces.push([idx[0], idx[j], idx[j + 1]]);
            }
        } else {
            let k = i32_at(o) as usize;
            o += 4;
            let idx: Vec<i32> = (0..k).map(|j| i32_at(o + 4 * j)).collect();
            o += 4 * k;
            for strip in idx.split(|&i| i < 0) {
                for j in 0..strip.len().saturating_sub(2) {
                    let (a, b, c) = (strip[j] as u32, strip[j + 1] as u32, strip[j + 2] as u32);
                    if a == b || b == c || a == c {
                        continue;
                    }
                    faces.push(if j % 2 == 0 { [a, b, c] } else { [b, a, c] });
                }
            }
        }
    }
    let mut m = TriMesh::new(pos, faces);
    if m.signed_volume() < 0.0 {
        for f in &mut m.faces {
            f.swap(1, 2);
        }
    }
    m
}

fn load(name: &str) -> Option<TriMesh> {
    let path = mesh_dir()?.join(name);
    let m = if name.ends_with(".obj") {
        read_obj(&std::fs::read_to_string(&path).unwrap())
    } else if name.ends_with(".off") {
        read_off(&std::fs::read_to_string(&path).unwrap())
    } else {
        read_ply(&std::fs::read(&path).unwrap())
    };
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
