//! Mesh I/O: round trips, every supported format variant, hostile input, and the real meshes.

mod common;
use common::Rng;

use glam::DVec3;
use shrinkwrap::mesh::io::{read_mesh, read_mesh_from_bytes, write_atomically, write_mesh};
use shrinkwrap::{Error, TriMesh};
use std::path::Path;

/// A slightly irregular octahedron (coordinates that need all 17 digits).
fn octahedron() -> TriMesh {
    let s = 1.0 / 3.0;
    let p = vec![
        DVec3::new(1.0 + s, 0.1, -0.2),
        DVec3::new(-1.0, 0.0, std::f64::consts::PI * 1e-7),
        DVec3::new(0.0, 1.0, 1e-300),
        DVec3::new(0.0, -1.0 - s, 0.0),
        DVec3::new(0.0, 0.0, 1.0 + 1e-15),
        DVec3::new(1e10 * s, 0.0, -1.0),
    ];
    let f = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    TriMesh::new(p, f)
}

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

fn read_str(text: &str, ext: &str) -> shrinkwrap::Result<shrinkwrap::mesh::io::Loaded> {
    read_mesh_from_bytes(text.as_bytes(), ext)
}

#[test]
fn round_trip_obj_and_ply() {
    let dir = tempfile::tempdir().unwrap();
    for m in [octahedron(), tetra()] {
        for name in ["a.obj", "b.ply", "C.OBJ", "d.PLY"] {
            let path = dir.path().join(name);
            write_mesh(&path, &m).unwrap();
            let back = read_mesh(&path).unwrap();
            assert_eq!(back.mesh, m, "{name}");
            assert!(back.notes.is_empty(), "{name}: {:?}", back.notes);
        }
    }
    // Only the output files remain: no temporaries left behind.
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["C.OBJ", "a.obj", "b.ply", "d.PLY"]);
}

#[test]
fn ply_float32_round_trip() {
    let mut buf = Vec::new();
    shrinkwrap::mesh::io::write_ply(&mut buf, &tetra(), false).unwrap();
    assert_eq!(read_mesh_from_bytes(&buf, "ply").unwrap().mesh, tetra());
}

#[test]
fn write_unsupported_extension_and_failed_write() {
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(
        write_mesh(&dir.path().join("x.stl"), &tetra()),
        Err(Error::UnsupportedFormat { .. })
    ));
    assert!(matches!(
        write_mesh(&dir.path().join("no/such/dir/x.obj"), &tetra()),
        Err(Error::Write { .. })
    ));
    // A writer that fails half way leaves neither the target nor a temporary file.
    let target = dir.path().join("out.txt");
    let r = write_atomically(&target, |w| {
        w.write_all(b"partial")?;
        Err(std::io::Error::other("boom"))
    });
    assert!(matches!(r, Err(Error::Write { .. })));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An existing file is replaced only on success.
    std::fs::write(&target, "old").unwrap();
    let _ = write_atomically(&target, |_| Err(std::io::Error::other("boom")));
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
    write_atomically(&target, |w| w.write_all(b"new")).unwrap();
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
}

#[test]
fn unsupported_extension_and_missing_file() {
    assert!(matches!(
        read_mesh(Path::new("x.3ds")),
        Err(Error::UnsupportedFormat { .. })
    ));
    assert!(matches!(
        read_mesh(Path::new("x")),
        Err(Error::UnsupportedFormat { .. })
    ));
    assert!(matches!(
        read_mesh(Path::new("/nonexistent/x.obj")),
        Err(Error::Io { .. })
    ));
    // A folder (even one named like a mesh) is named as such, with what to do instead.
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("meshes.obj");
    std::fs::create_dir(&folder).unwrap();
    for p in [dir.path(), folder.as_path()] {
        let e = read_mesh(p).expect_err("a folder is refused");
        assert!(matches!(e, Error::Io { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("it is a folder") && msg.contains("shrinkwrap batch"),
            "{msg}"
        );
    }
}

#[test]
fn obj_quads_slashes_and_negative_indices() {
    let text = "# cube-ish\nmtllib x.mtl\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\r\n\
                vt 0 0\nvn 0 0 1\ng grp\nusemtl m\ns 1\n\
                f 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -2//1 -1//1\nf 1/1 3/1 2/1\n";
    let l = read_str(text, "obj").unwrap();
    assert_eq!(l.mesh.positions.len(), 4);
    assert_eq!(l.mesh.faces, [[0, 1, 2], [0, 2, 3], [0, 2, 3], [0, 2, 1]]);
    assert!(
        l.notes.iter().any(|n| n.contains("fan-triangulated")),
        "{:?}",
        l.notes
    );
}

#[test]
fn obj_errors() {
    assert!(matches!(
        read_str("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "obj"),
        Err(Error::IndexOutOfRange {
            face: 0,
            index: 3,
            vertices: 3
        })
    ));
    for bad in [
        "v 0 0 0\nf 0 1 2\n",
        "v 0 0 0\nf -2 1 1\n",
        "v 0 0\n",
        "v 0 0 x\n",
        "v 0 0 0\nv 1 0 0\nf 1 2\n",
        "v 0 0 0\nf 1 a 2\n",
        "\u{1}\u{2} garbage\n",
    ] {
        assert!(
            matches!(read_str(bad, "obj"), Err(Error::Parse { .. })),
            "{bad:?}"
        );
    }
    // Non-UTF8 in a comment is fine; in a number it is an error.
    assert!(
        read_mesh_from_bytes(b"# \xff\xfe\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "obj").is_ok()
    );
    // A file without faces is an empty mesh.
    assert!(matches!(
        read_str("# nothing\nv 0 0 0\n", "obj"),
        Err(Error::EmptyMesh {
            vertices: 1,
            faces: 0
        })
    ));
    assert!(read_mesh_from_bytes(b"v 0 \xff 0\n", "obj").is_err());
}

#[test]
fn off_variants() {
    let plain = "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(read_str(plain, "off").unwrap().mesh, tetra());
    let commented = "# a comment\nOFF # trailing\n\n# more\n4 4 0\n0 0 0\n1 0 0 # x\n0 1 0\n\
                     0 0 1\n3 0 2 1\n3 0 1 3 255 0 0\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(read_str(commented, "off").unwrap().mesh, tetra());
    let headerless = "4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(read_str(headerless, "off").unwrap().mesh, tetra());
    let same_line = "OFF 4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(read_str(same_line, "off").unwrap().mesh, tetra());
    let coff = "COFF\n4 4 6\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n0 1 0 1 1 1 1\n0 0 1 1 1 1 1\n\
                3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
    assert_eq!(read_str(coff, "off").unwrap().mesh, tetra());
    let quad = "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    let l = read_str(quad, "off").unwrap();
    assert_eq!(l.mesh.faces, [[0, 1, 2], [0, 2, 3]]);
    assert_eq!(l.notes.len(), 1);
}

#[test]
fn off_errors() {
    assert!(matches!(
        read_str("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "off"),
        Err(Error::IndexOutOfRange {
            face: 0,
            index: 3,
            vertices: 3
        })
    ));
    for bad in [
        "",
        "OFF\n",
        "OFF\n1000000000000 1000000000000 0\n0 0 0\n",
        "OFF\n3 1 0\n0 0 0\n1 0 0\n",
        "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n",
        "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n",
        "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n",
        "OFF\n-3 1 0\n",
        "OFF BINARY\n",
        "4OFF\n1 0 0\n0 0 0 0\n",
    ] {
        assert!(
            matches!(read_str(bad, "off"), Err(Error::Parse { .. })),
            "{bad:?}"
        );
    }
}

/// STL corners of the tetrahedron's faces.
fn tetra_stl_ascii() -> String {
    let m = tetra();
    let mut s = String::from("solid tetra\n");
    for f in 0..m.faces.len() {
        s += "  facet normal 0 0 0\n    outer loop\n";
        for p in m.corners(f) {
            s += &format!("      vertex {} {} {}\n", p.x, p.y, p.z);
        }
        s += "    endloop\n  endfacet\n";
    }
    s + "endsolid tetra\n"
}

fn tetra_stl_binary(header: &[u8]) -> Vec<u8> {
    let m = tetra();
    let mut b = vec![0u8; 80];
    b[..header.len()].copy_from_slice(header);
    b.extend_from_slice(&(m.faces.len() as u32).to_le_bytes());
    for f in 0..m.faces.len() {
        b.extend_from_slice(&[0u8; 12]);
        for p in m.corners(f) {
            for c in [p.x, p.y, p.z] {
                b.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

/// Same vertex count and the same faces as corner positions, in order.
fn assert_same_shape(a: &TriMesh, b: &TriMesh) {
    assert_eq!(a.positions.len(), b.positions.len());
    assert_eq!(a.faces.len(), b.faces.len());
    for f in 0..a.faces.len() {
        assert_eq!(a.corners(f), b.corners(f), "face {f}");
    }
}

#[test]
fn stl_ascii_and_binary() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("t.stl");
    std::fs::write(&a, tetra_stl_ascii()).unwrap();
    let l = read_mesh(&a).unwrap();
    assert_same_shape(&l.mesh, &tetra());
    assert!(l.notes[0].contains("merged 12"), "{:?}", l.notes);
    let upper = tetra_stl_ascii().to_uppercase();
    assert_same_shape(&read_str(&upper, "stl").unwrap().mesh, &tetra());
    // Binary, including a header that starts with "solid" (some exporters do that).
    for header in [&b"binary"[..], b"solid but binary"] {
        let b = dir.path().join("t.STL");
        std::fs::write(&b, tetra_stl_binary(header)).unwrap();
        assert_same_shape(&read_mesh(&b).unwrap().mesh, &tetra());
    }
    let mut bad = tetra_stl_binary(b"x");
    bad.pop();
    assert!(matches!(
        read_mesh_from_bytes(&bad, "stl"),
        Err(Error::Parse { .. })
    ));
    let truncated = tetra_stl_ascii();
    let truncated = &truncated[..truncated.len() / 2];
    assert!(matches!(
        read_str(truncated, "stl"),
        Err(Error::Parse { .. })
    ));
}

fn ply_header(format: &str, vertex_type: &str, face: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment test\nelement vertex 4\nproperty {vertex_type} x\n\
         property {vertex_type} y\nproperty {vertex_type} z\nproperty uchar red\n{face}end_header\n"
    )
}

#[test]
fn ply_ascii_and_binary_variants() {
    let m = tetra();
    // ASCII with an extra per-vertex and per-face property.
    let mut s = ply_header(
        "ascii",
        "float",
        "element face 4\nproperty uchar flags\nproperty list uchar int vertex_indices\n",
    );
    for p in &m.positions {
        s += &format!("{} {} {} 7\n", p.x, p.y, p.z);
    }
    for f in &m.faces {
        s += &format!("1 3 {} {} {}\n", f[0], f[1], f[2]);
    }
    assert_eq!(read_str(&s, "ply").unwrap().mesh, m);

    // Binary both endians, double coordinates, `vertex_index` as ushort/uint lists.
    for (fmt, be) in [("binary_little_endian", false), ("binary_big_endian", true)] {
        for (count_ty, idx_ty) in [("uchar", "int"), ("ushort", "uint"), ("int", "ushort")] {
            let face = format!("element face 4\nproperty list {count_ty} {idx_ty} vertex_index\n");
            let mut b = ply_header(fmt, "double", &face).into_bytes();
            let put = |b: &mut Vec<u8>, bytes: &[u8]| {
                if be {
                    b.extend(bytes.iter().rev());
                } else {
                    b.extend_from_slice(bytes);
                }
            };
            let put_int = |b: &mut Vec<u8>, ty: &str, v: u32| match ty {
                "uchar" => put(b, &(v as u8).to_le_bytes()),
                "ushort" => put(b, &(v as u16).to_le_bytes()),
                _ => put(b, &v.to_le_bytes()),
            };
            for p in &m.positions {
                for c in [p.x, p.y, p.z] {
                    put(&mut b, &c.to_le_bytes());
                }
                b.push(7);
            }
            for f in &m.faces {
                put_int(&mut b, count_ty, 3);
                for &i in f {
                    put_int(&mut b, idx_ty, i);
                }
            }
            assert_eq!(
                read_mesh_from_bytes(&b, "ply").unwrap().mesh,
                m,
                "{fmt} {count_ty}"
            );
            // Truncated anywhere in the body: a parse error.
            let body_start = b.len() - (4 * 25 + 4 * 13);
            for cut in [body_start, body_start + 7, b.len() - 30, b.len() - 1] {
                assert!(
                    matches!(
                        read_mesh_from_bytes(&b[..cut], "ply"),
                        Err(Error::Parse { .. })
                    ),
                    "{fmt} cut at {cut}"
                );
            }
        }
    }
}

#[test]
fn ply_tristrips() {
    // A strip over a 2x3 grid of vertices with a strip-joining repeat, then a short strip.
    let mut s = String::from(
        "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\n\
         property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n",
    );
    for (x, y) in [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1)] {
        s += &format!("{x} {y} 0\n");
    }
    s += "9 0 1 2 3 3 4 -1 4 5\n";
    let l = read_str(&s, "ply").unwrap();
    // Windows (0,1,2) (1,2,3) (2,3,3) (3,3,4); odd ones swap their first two corners, and
    // the last two repeat an index. The strip after -1 has only two indices.
    assert_eq!(l.mesh.faces, [[0, 1, 2], [2, 1, 3]]);
    assert!(
        l.notes.iter().any(|n| n.contains("2 strip-joining")),
        "{:?}",
        l.notes
    );
}

#[test]
fn ply_errors() {
    let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n\
                property float x\nproperty float y\nproperty float z\nelement face 1000000000000\n\
                property list uchar int vertex_indices\nend_header\n\x00\x00\x00\x00";
    match read_str(huge, "ply") {
        Err(Error::Parse { message, .. }) => assert!(message.contains("promises"), "{message}"),
        r => panic!("{:?}", r.map(|l| l.mesh.faces.len())),
    }
    // A list length far beyond the data.
    let mut b = ply_header(
        "binary_little_endian",
        "float",
        "element face 1\nproperty list uint int vertex_indices\n",
    )
    .into_bytes();
    b.extend(std::iter::repeat_n(0u8, 4 * 13));
    b.extend_from_slice(&u32::MAX.to_le_bytes());
    b.extend_from_slice(&[0u8; 12]);
    assert!(matches!(
        read_mesh_from_bytes(&b, "ply"),
        Err(Error::Parse { .. })
    ));
    let oob = ply_header(
        "ascii",
        "float",
        "element face 1\nproperty list uchar int vertex_indices\n",
    ) + "0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n3 0 1 4\n";
    assert!(matches!(
        read_str(&oob, "ply"),
        Err(Error::IndexOutOfRange {
            face: 0,
            index: 4,
            vertices: 4
        })
    ));
    for bad in [
        "",
        "ply\n",
        "ply\nformat ascii 1.0\nend_header\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n",
        "ply\nformat weird 1.0\nend_header\n",
        "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
         property float z\nend_header\n0 0\n",
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
         property float z\nend_header\n0 0 zz\n",
    ] {
        assert!(
            matches!(read_str(bad, "ply"), Err(Error::Parse { .. })),
            "{bad:?}"
        );
    }
    assert!(read_mesh_from_bytes(b"ply\nformat \xff\nend_header\n", "ply").is_err());
}

#[test]
fn garbage_never_panics() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for ext in ["obj", "ply", "off", "stl"] {
        let mut errors = 0;
        for _ in 0..400 {
            let n = (rng.next_u64() % 600) as usize;
            let buf: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            if read_mesh_from_bytes(&buf, ext).is_err() {
                errors += 1;
            }
            // Valid magic followed by garbage.
            let mut with_magic = match ext {
                "ply" => b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n".to_vec(),
                "off" => b"OFF\n".to_vec(),
                "stl" => b"solid x\n".to_vec(),
                _ => b"v 0 0 0\n".to_vec(),
            };
            with_magic.extend_from_slice(&buf);
            if read_mesh_from_bytes(&with_magic, ext).is_err() {
                errors += 1;
            }
        }
        assert_eq!(errors, 800, "{ext}: every garbage buffer must be rejected");
    }
}

#[test]
fn mutated_valid_files_never_panic() {
    // Flip random bytes of valid files of every format; any result but a panic is fine.
    let m = tetra();
    let mut ply = Vec::new();
    shrinkwrap::mesh::io::write_ply(&mut ply, &m, false).unwrap();
    let mut obj = Vec::new();
    shrinkwrap::mesh::io::write_obj(&mut obj, &m).unwrap();
    let off =
        b"OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n".to_vec();
    let files = [
        ("ply", ply),
        ("obj", obj),
        ("off", off),
        ("stl", tetra_stl_ascii().into_bytes()),
        ("stl", tetra_stl_binary(b"b")),
    ];
    let mut rng = Rng(12345);
    for (ext, f) in &files {
        for _ in 0..300 {
            let mut g = f.clone();
            for _ in 0..1 + rng.next_u64() % 4 {
                let i = (rng.next_u64() % g.len() as u64) as usize;
                g[i] = rng.next_u64() as u8;
            }
            if rng.next_u64().is_multiple_of(3) {
                g.truncate((rng.next_u64() % g.len() as u64) as usize);
            }
            let _ = read_mesh_from_bytes(&g, ext);
        }
    }
}

#[test]
fn real_meshes_load_with_readme_counts() {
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
        ("bad/stanford-bunny.obj", 35947, 69451),
        ("bad/cow.obj", 2903, 5804),
        ("bad/fertility.off", 4494, 9000),
    ];
    for &(name, v, f) in expect {
        let l = read_mesh(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            (l.mesh.positions.len(), l.mesh.faces.len()),
            (v, f),
            "{name}"
        );
    }
}

#[test]
fn real_meshes_round_trip() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    for name in ["horse.ply", "spot.obj", "fandisk.off"] {
        let m = read_mesh(&dir.join(name)).unwrap().mesh;
        for out in ["o.obj", "o.ply"] {
            let p = tmp.path().join(out);
            write_mesh(&p, &m).unwrap();
            assert_eq!(read_mesh(&p).unwrap().mesh, m, "{name} -> {out}");
        }
    }
}

#[test]
fn real_mesh_through_binary_stl_is_merged_back() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let m = read_mesh(&dir.join("decimated-knight.off")).unwrap().mesh;
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(m.faces.len() as u32).to_le_bytes());
    for f in 0..m.faces.len() {
        b.extend_from_slice(&[0u8; 12]);
        for p in m.corners(f) {
            for c in [p.x, p.y, p.z] {
                b.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    let l = read_mesh_from_bytes(&b, "stl").unwrap();
    assert_eq!((l.mesh.positions.len(), l.mesh.faces.len()), (502, 1000));
    let (v, _) = shrinkwrap::mesh::validate::validate(l.mesh).unwrap();
    assert_eq!(v.euler_characteristic(), 2);
}
