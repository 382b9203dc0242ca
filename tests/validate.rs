//! Validation: every error from a small in-code mesh, the safe repairs, and the real meshes.

mod common;

use common::cube;

use glam::DVec3;
use shrinkwrap::mesh::io::read_mesh;
use shrinkwrap::mesh::validate::validate;
use shrinkwrap::{Error, TriMesh};

fn tetra() -> TriMesh {
    TriMesh::new(
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        ],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
}

/// A torus grid of n x m quads, split into triangles.
fn torus(n: u32, m: u32) -> TriMesh {
    let mut p = Vec::new();
    for i in 0..n {
        for j in 0..m {
            let (u, v) = (
                i as f64 / n as f64 * std::f64::consts::TAU,
                j as f64 / m as f64 * std::f64::consts::TAU,
            );
            let r = 2.0 + 0.5 * v.cos();
            p.push(DVec3::new(r * u.cos(), r * u.sin(), 0.5 * v.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % n) * m + (j % m);
    let mut f = Vec::new();
    for i in 0..n {
        for j in 0..m {
            f.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            f.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(p, f)
}

#[test]
fn good_shapes_pass_unchanged() {
    for m in [tetra(), cube()] {
        let (out, notes) = validate(m.clone()).unwrap();
        assert_eq!(out, m);
        assert!(notes.is_empty(), "{notes:?}");
    }
}

#[test]
fn empty() {
    assert!(matches!(
        validate(TriMesh::default()),
        Err(Error::EmptyMesh { .. })
    ));
    let mut m = tetra();
    m.faces.clear();
    assert!(matches!(
        validate(m),
        Err(Error::EmptyMesh {
            vertices: 4,
            faces: 0
        })
    ));
}

#[test]
fn index_out_of_range() {
    let mut m = tetra();
    m.faces[2][1] = 9;
    assert!(matches!(
        validate(m),
        Err(Error::IndexOutOfRange {
            face: 2,
            index: 9,
            vertices: 4
        })
    ));
}

#[test]
fn non_finite() {
    let mut m = tetra();
    m.positions[2].y = f64::NAN;
    assert!(matches!(
        validate(m),
        Err(Error::NonFiniteCoordinate { vertex: 2, .. })
    ));
    let mut m = tetra();
    m.positions[3].z = f64::INFINITY;
    assert!(matches!(
        validate(m),
        Err(Error::NonFiniteCoordinate { vertex: 3, .. })
    ));
}

#[test]
fn degenerate_faces() {
    // Zero area: vertex 3 moved onto the segment 0-1, making face [0,1,3] collinear.
    let mut m = tetra();
    m.positions[3] = DVec3::new(0.5, 0.0, 0.0);
    assert!(matches!(
        validate(m),
        Err(Error::DegenerateFaces {
            count: 1,
            first_face: 1
        })
    ));
    // Repeated index.
    let mut m = tetra();
    m.faces.push([0, 0, 1]);
    assert!(matches!(
        validate(m),
        Err(Error::DegenerateFaces {
            count: 1,
            first_face: 4
        })
    ));
}

#[test]
fn open_box_is_not_closed() {
    let mut m = cube();
    m.faces.truncate(10); // drop one side (two triangles)
    match validate(m) {
        Err(
            e @ Error::NotClosed {
                boundary_edges: 4,
                boundary_loops: 1,
                ..
            },
        ) => {
            let msg = e.to_string();
            assert!(msg.contains("4 boundary edges in 1 hole ("), "{msg}");
        }
        r => panic!("{r:?}"),
    }
}

#[test]
fn two_tetrahedra_are_two_components() {
    let mut m = tetra();
    let t = tetra();
    m.positions
        .extend(t.positions.iter().map(|p| *p + DVec3::splat(5.0)));
    m.faces.extend(t.faces.iter().map(|f| f.map(|i| i + 4)));
    match validate(m) {
        Err(Error::MultipleComponents {
            components: 2,
            sizes,
        }) => assert_eq!(sizes, [4, 4]),
        r => panic!("{r:?}"),
    }
}

#[test]
fn torus_has_genus_one() {
    match validate(torus(8, 6)) {
        Err(Error::NotGenusZero { genus: 1, euler: 0 }) => {}
        r => panic!("{r:?}"),
    }
}

#[test]
fn fin_is_non_manifold_edge() {
    let mut m = tetra();
    m.positions.push(DVec3::new(1.0, 1.0, -1.0));
    m.faces.push([0, 1, 4]); // a third face on edge 0-1
    match validate(m) {
        Err(Error::NonManifoldEdge {
            count: 1,
            first_edge: [0, 1],
        }) => {}
        r => panic!("{r:?}"),
    }
}

#[test]
fn duplicate_face_is_non_manifold_edge() {
    let mut m = tetra();
    m.faces.push(m.faces[0]);
    assert!(matches!(
        validate(m),
        Err(Error::NonManifoldEdge { count: 3, .. })
    ));
}

#[test]
fn tetrahedra_sharing_a_vertex_pinch() {
    let mut m = tetra();
    let t = tetra();
    // Second tetrahedron mirrored through vertex 0 (at the origin), sharing only vertex 0.
    m.positions.extend(t.positions[1..].iter().map(|p| -*p));
    let map = |i: u32| if i == 0 { 0 } else { i + 3 };
    // Mirroring reverses orientation, so reverse the faces too.
    m.faces
        .extend(t.faces.iter().map(|f| [map(f[0]), map(f[2]), map(f[1])]));
    match validate(m) {
        Err(Error::NonManifoldVertex {
            count: 1,
            first_vertex: 0,
            fans: 2,
        }) => {}
        r => panic!("{r:?}"),
    }
}

#[test]
fn moebius_like_closed_surface_is_not_orientable() {
    // A closed non-orientable surface: the 6-vertex real projective plane, 10 faces.
    let p: Vec<DVec3> = (0..6)
        .map(|i| {
            let a = i as f64;
            DVec3::new(a.cos(), a.sin(), 0.1 * a * a)
        })
        .collect();
    let f = vec![
        [0, 1, 2],
        [0, 2, 3],
        [0, 3, 4],
        [0, 4, 5],
        [0, 5, 1],
        [1, 2, 4],
        [2, 3, 5],
        [3, 4, 1],
        [4, 5, 2],
        [5, 1, 3],
    ];
    // Orientation of the list does not matter: RP2 admits no consistent orientation.
    match validate(TriMesh::new(p, f)) {
        Err(Error::NotOrientable) => {}
        r => panic!("{r:?}"),
    }
}

#[test]
fn flipped_face_is_made_consistent() {
    let mut m = tetra();
    m.faces[1].swap(1, 2);
    let (out, notes) = validate(m).unwrap();
    assert_eq!(out.faces, tetra().faces);
    assert!(notes.iter().any(|n| n.contains("consistent")), "{notes:?}");
}

#[test]
fn inward_mesh_is_flipped_outward() {
    let mut m = cube();
    for f in &mut m.faces {
        f.swap(0, 1);
    }
    assert!(m.signed_volume() < 0.0);
    let (out, notes) = validate(m).unwrap();
    assert!((out.signed_volume() - 1.0).abs() < 1e-12);
    assert!(notes.iter().any(|n| n.contains("inward")), "{notes:?}");
    let mut t = tetra();
    for f in &mut t.faces {
        f.swap(1, 2);
    }
    let (out, _) = validate(t).unwrap();
    assert!(out.signed_volume() > 0.0);
}

/// Orientation is decided by the signed volume, which must not cancel away far from the
/// origin: a small sphere at 3e5 keeps its orientation, and flipped it is turned back.
#[test]
fn orientation_is_right_far_from_the_origin() {
    let shift = glam::DVec3::new(1e5, -2e5, 3e5);
    let mut m = shrinkwrap::shapes::icosphere(3);
    m.positions.iter_mut().for_each(|p| *p = *p * 0.5 + shift);
    let vol = 4.0 / 3.0 * std::f64::consts::PI * 0.125;
    assert!(
        (m.signed_volume() - vol).abs() < 0.05 * vol,
        "{}",
        m.signed_volume()
    );
    let (out, notes) = validate(m.clone()).unwrap();
    assert_eq!(out.faces, m.faces);
    assert!(!notes.iter().any(|n| n.contains("inward")), "{notes:?}");
    for f in &mut m.faces {
        f.swap(1, 2);
    }
    assert!(m.signed_volume() < 0.0);
    let (out, notes) = validate(m).unwrap();
    assert!(out.signed_volume() > 0.0);
    assert!(notes.iter().any(|n| n.contains("inward")), "{notes:?}");
}

#[test]
fn unreferenced_vertex_is_dropped() {
    let mut m = tetra();
    m.positions.insert(1, DVec3::new(9.0, 9.0, 9.0));
    for f in &mut m.faces {
        for i in f.iter_mut() {
            if *i >= 1 {
                *i += 1;
            }
        }
    }
    let (out, notes) = validate(m).unwrap();
    assert_eq!(out, tetra());
    assert!(
        notes.iter().any(|n| n.contains("1 unreferenced")),
        "{notes:?}"
    );
}

#[test]
fn cube_split_at_seams_is_merged() {
    let c = cube();
    // Every quad (pair of triangles) gets its own 4 vertices: 24 vertices.
    let mut p = Vec::new();
    let mut f = Vec::new();
    for q in c.faces.chunks(2) {
        let base = p.len() as u32;
        let ids = [q[0][0], q[0][1], q[0][2], q[1][2]];
        p.extend(ids.iter().map(|&i| c.positions[i as usize]));
        f.push([base, base + 1, base + 2]);
        f.push([base, base + 2, base + 3]);
    }
    let m = TriMesh::new(p, f);
    assert_eq!(m.positions.len(), 24);
    let (out, notes) = validate(m).unwrap();
    assert_eq!(out.positions.len(), 8);
    assert_eq!(out.faces.len(), 12);
    assert_eq!(out.euler_characteristic(), 2);
    assert!((out.signed_volume() - 1.0).abs() < 1e-12);
    assert!(notes.iter().any(|n| n.contains("merged 16")), "{notes:?}");
}

#[test]
fn duplicates_that_do_not_close_are_not_merged() {
    // Open box split at seams: merging cannot close it; the report is the original problem.
    let c = cube();
    let mut p = Vec::new();
    let mut f = Vec::new();
    for q in c.faces.chunks(2).take(5) {
        let base = p.len() as u32;
        let ids = [q[0][0], q[0][1], q[0][2], q[1][2]];
        p.extend(ids.iter().map(|&i| c.positions[i as usize]));
        f.push([base, base + 1, base + 2]);
        f.push([base, base + 2, base + 3]);
    }
    match validate(TriMesh::new(p, f)) {
        Err(Error::NotClosed {
            boundary_edges: 20,
            boundary_loops: 5,
            ..
        }) => {}
        r => panic!("{r:?}"),
    }
}

#[test]
fn real_meshes_validate() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let expect: &[(&str, usize, usize)] = &[
        ("decimated-knight.off", 502, 1000),
        ("spot.obj", 2930, 5856),
        ("fandisk.off", 6475, 12946),
        ("hammer.obj", 30082, 60160),
        ("armadillo.obj", 43243, 86482),
        ("horse.ply", 48485, 96966),
        ("scorpion.obj", 49997, 99990),
        ("igea.ply", 134345, 268686),
    ];
    for &(name, v, f) in expect {
        let t = std::time::Instant::now();
        let loaded = read_mesh(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (mesh, notes) = validate(loaded.mesh).unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!("{name}: {:?} {:?} {:?}", t.elapsed(), loaded.notes, notes);
        assert_eq!((mesh.positions.len(), mesh.faces.len()), (v, f), "{name}");
        assert_eq!(mesh.euler_characteristic(), 2, "{name}");
        assert!(mesh.signed_volume() > 0.0, "{name}");
        // Nothing to repair but horse's inward orientation (igea's strips come out consistent).
        if name == "horse.ply" {
            assert!(
                notes.len() == 1 && notes[0].contains("inward"),
                "{name}: {notes:?}"
            );
        } else {
            assert!(notes.is_empty(), "{name}: {notes:?}");
        }
    }
}

#[test]
fn real_bad_meshes_are_rejected() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let bad = dir.join("bad");
    let load = |n: &str| {
        read_mesh(&bad.join(n))
            .unwrap_or_else(|e| panic!("{n}: {e}"))
            .mesh
    };
    match validate(load("stanford-bunny.obj")) {
        Err(Error::NotClosed {
            boundary_edges: 223,
            boundary_loops: 5,
            ..
        }) => {}
        r => panic!("bunny: {r:?}"),
    }
    match validate(load("cow.obj")) {
        Err(Error::NonManifoldVertex {
            count: 1,
            first_vertex: 253,
            fans: 2,
        }) => {}
        r => panic!("cow: {r:?}"),
    }
    match validate(load("fertility.off")) {
        Err(Error::NotGenusZero {
            genus: 4,
            euler: -6,
        }) => {}
        r => panic!("fertility: {r:?}"),
    }
}
#[test]
fn real_bad_mesh_messages_say_what_and_where() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    for (n, want) in [
        ("bad/stanford-bunny.obj", "223 boundary edges in 5 holes"),
        (
            "bad/cow.obj",
            "vertex 253, whose faces form 2 separate fans",
        ),
        ("bad/fertility.off", "genus 4"),
    ] {
        let l = read_mesh(&dir.join(n)).unwrap();
        let msg = validate(l.mesh).unwrap_err().to_string();
        assert!(msg.contains(want), "{n}: {msg}");
    }
}
