//! Progressive transmission (paper Sect. 8.1): predictors, the stream, and the decoder under
//! loss, reordering and damage. On shapes built here (a remeshed ellipsoid, and a hierarchy
//! whose base has vertices of valence 3, 4, 5, 7 and 8) and, when present, a real mesh.

mod common;

use glam::DVec3;
use shrinkwrap::kernels::CpuKernels;
use shrinkwrap::mesh::Topology;
use shrinkwrap::mesh::io::write_obj;
use shrinkwrap::progressive::format::{self, Stream, StreamError, level_sizes, slot_offsets};
use shrinkwrap::progressive::predict::{Level, predict};
use shrinkwrap::progressive::{
    DecodeOptions, EncodeOptions, Encoded, Hierarchy, Predictor, decode, decode_bytes, encode,
};
use shrinkwrap::subdivide::split;
use shrinkwrap::{Options, TriMesh, shapes};
use std::collections::HashSet;
use std::process::Command;
use std::sync::OnceLock;

const PREDICTORS: [Predictor; 2] = [Predictor::Loop, Predictor::Butterfly];

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// An ellipsoid remeshed to level 3, with the input it was remeshed from.
fn ellipsoid() -> &'static (TriMesh, Vec<TriMesh>) {
    static CELL: OnceLock<(TriMesh, Vec<TriMesh>)> = OnceLock::new();
    CELL.get_or_init(|| {
        let mesh = shapes::ellipsoid(DVec3::new(1.0, 0.7, 0.45), 4);
        let mut opts = Options::default();
        opts.wrap.levels = 3;
        opts.skip_metrics = true;
        let r = shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).expect("remesh");
        (r.input, r.hierarchy.levels)
    })
}

/// The base of the synthetic hierarchy: a heptagonal bipyramid with one face split 1-to-3,
/// so its vertices have valences 3, 4, 5, 7 and 8 (and the split adds valence 6).
fn odd_base() -> TriMesh {
    let k = 7;
    let mut p = vec![DVec3::Z, -DVec3::Z];
    for i in 0..k {
        let t = std::f64::consts::TAU * i as f64 / k as f64;
        p.push(DVec3::new(t.cos(), t.sin(), 0.0));
    }
    let r = |i: usize| (2 + i % k) as u32;
    let mut faces = vec![];
    for i in 0..k {
        if i > 0 {
            faces.push([0, r(i), r(i + 1)]);
        }
        faces.push([1, r(i + 1), r(i)]);
    }
    // Face (top, r0, r1) split at its centroid.
    let c = p.len() as u32;
    p.push(((p[0] + p[2] + p[3]) / 3.0).normalize());
    faces.extend([[0, r(0), c], [r(0), r(1), c], [r(1), 0, c]]);
    TriMesh::new(p, faces)
}

/// Levels 0 … m of the synthetic hierarchy: sphere midpoints, then a bumpy radius.
fn odd_hierarchy(m: u32) -> Vec<TriMesh> {
    let bump = |q: DVec3| {
        let q = q.normalize();
        q * (1.0 + 0.12 * (4.0 * q.x).sin() * (3.0 * q.y).cos() + 0.05 * (7.0 * q.z).sin())
    };
    let mut sphere = odd_base();
    let mut levels = vec![];
    for l in 0..=m {
        levels.push(TriMesh::new(
            sphere.positions.iter().map(|&q| bump(q)).collect(),
            sphere.faces.clone(),
        ));
        if l < m {
            let s = split(sphere.positions.len(), &sphere.faces);
            let mut pos = sphere.positions.clone();
            for &[a, b] in &s.edges {
                pos.push((sphere.positions[a as usize] + sphere.positions[b as usize]).normalize());
            }
            sphere = TriMesh::new(pos, s.faces);
        }
    }
    levels
}

fn hierarchies() -> Vec<(&'static str, Hierarchy)> {
    vec![
        (
            "ellipsoid",
            Hierarchy::from_levels(&ellipsoid().1).expect("nested"),
        ),
        (
            "odd valences",
            Hierarchy::from_levels(&odd_hierarchy(3)).expect("nested"),
        ),
    ]
}

fn enc(h: &Hierarchy, predictor: Predictor) -> Encoded {
    let opts = EncodeOptions {
        predictor,
        packet_bytes: 128,
        ..Default::default()
    };
    encode(h, &opts).expect("encode")
}

/// The quantization bound of the full stream: ½·√(2·q_t² + q²) per vertex.
fn bound(e: &Encoded) -> f64 {
    let [t, _, n] = e.steps;
    0.5 * (2.0 * t * t + n * n).sqrt() * (1.0 + 1e-9)
}

fn obj_bytes(m: &TriMesh) -> Vec<u8> {
    let mut v = vec![];
    write_obj(&mut v, m).unwrap();
    v
}

// ---- predictors -------------------------------------------------------------------------------

#[test]
fn predictors_are_affine_invariant_at_every_valence() {
    let base = odd_base();
    let mut valences: Vec<usize> = (0..base.positions.len())
        .map(|v| {
            Topology::new(base.positions.len(), &base.faces)
                .neighbours(v)
                .len()
        })
        .collect();
    valences.sort_unstable();
    valences.dedup();
    assert_eq!(
        valences,
        vec![3, 4, 5, 7, 8],
        "the base should have these valences"
    );
    // Two levels: the second has valence-6 vertices next to extraordinary ones.
    let levels = odd_hierarchy(1);
    for mesh in &levels {
        let level = Level::new(mesh.positions.len(), mesh.faces.clone()).unwrap();
        let shift = DVec3::new(0.3, -1.7, 2.5);
        let scale = 1.9;
        let moved: Vec<DVec3> = mesh.positions.iter().map(|&p| p * scale + shift).collect();
        for predictor in PREDICTORS {
            let a = predict(predictor, &level, &mesh.positions);
            let b = predict(predictor, &level, &moved);
            assert_eq!(a.len(), level.next_vertex_count());
            for (p, q) in a.iter().zip(&b) {
                assert!(
                    (*p * scale + shift - *q).length() < 1e-12,
                    "{predictor:?}: not affine invariant"
                );
            }
            if predictor == Predictor::Butterfly {
                assert_eq!(&a[..mesh.positions.len()], &mesh.positions[..]);
            }
        }
    }
}

#[test]
fn predictors_converge_on_the_sphere() {
    // Butterfly interpolates, so repeated prediction from an icosahedron stays near the sphere;
    // Loop approximates, so it shrinks the shape. Both get smoother: the new vertices' offset
    // from the edge midpoints falls level by level.
    for predictor in PREDICTORS {
        let mut mesh = shapes::icosahedron();
        let mut radii = vec![];
        let mut offsets = vec![];
        for _ in 0..4 {
            let level = Level::new(mesh.positions.len(), mesh.faces.clone()).unwrap();
            let p = predict(predictor, &level, &mesh.positions);
            let off = level
                .edges
                .iter()
                .enumerate()
                .map(|(e, &[a, b])| {
                    let mid = 0.5 * (p[a as usize] + p[b as usize]);
                    (p[mesh.positions.len() + e] - mid).length()
                })
                .fold(0.0, f64::max);
            offsets.push(off);
            radii.push(p.iter().map(|q| q.length()).fold(f64::INFINITY, f64::min));
            mesh = TriMesh::new(p, level.next_faces.clone());
        }
        for w in offsets.windows(2) {
            assert!(w[1] < 0.6 * w[0], "{predictor:?}: offsets {offsets:?}");
        }
        match predictor {
            Predictor::Butterfly => assert!(radii[3] > 0.95, "{radii:?}"),
            Predictor::Loop => assert!(radii[3] < 0.9, "{radii:?}"),
        }
    }
}

// ---- the stream -------------------------------------------------------------------------------

#[test]
fn full_stream_reproduces_every_level_within_the_quantization_bound() {
    for (name, h) in hierarchies() {
        let m = h.depth();
        for predictor in PREDICTORS {
            let e = enc(&h, predictor);
            let bound = bound(&e);
            for level in 0..=m {
                let opts = DecodeOptions {
                    level: Some(level),
                    ..Default::default()
                };
                let (mesh, rep) = decode_bytes(&e.bytes, &opts).unwrap();
                assert_eq!(rep.packets_used, e.packets);
                assert_eq!(rep.packets_corrupt + rep.packets_invalid, 0);
                let faces = if level == m {
                    h.finest.faces.clone()
                } else {
                    h.levels[level as usize].faces.clone()
                };
                assert_eq!(mesh.faces, faces, "{name} {predictor:?} level {level}");
                let worst = mesh
                    .positions
                    .iter()
                    .zip(&h.finest.positions)
                    .map(|(p, q)| (*p - *q).length())
                    .fold(0.0, f64::max);
                assert!(
                    worst <= bound,
                    "{name} {predictor:?} level {level}: error {worst:e} > bound {bound:e}"
                );
                if level == m {
                    assert_eq!(mesh.positions, e.reconstruction, "decoder ≠ sender's loop");
                }
            }
        }
    }
}

#[test]
fn shuffled_and_duplicated_packets_give_identical_output() {
    for (name, h) in hierarchies() {
        for predictor in PREDICTORS {
            let e = enc(&h, predictor);
            let s = Stream::parse(&e.bytes).unwrap();
            let (reference, _) = decode_bytes(&e.bytes, &DecodeOptions::default()).unwrap();
            let reference = obj_bytes(&reference);
            let mut rng = 7;
            for _ in 0..3 {
                let mut packets = s.packets.clone();
                for _ in 0..5 {
                    let i = (splitmix(&mut rng) % packets.len() as u64) as usize;
                    packets.push(packets[i]);
                }
                for i in (1..packets.len()).rev() {
                    let j = (splitmix(&mut rng) % (i as u64 + 1)) as usize;
                    packets.swap(i, j);
                }
                let (mesh, rep) = decode(
                    &s.header,
                    s.stream_id,
                    packets,
                    0,
                    &DecodeOptions::default(),
                )
                .unwrap();
                assert_eq!(rep.packets_duplicate, 5);
                assert_eq!(obj_bytes(&mesh), reference, "{name} {predictor:?}");
            }
        }
    }
}

/// (level, vertex) of every coefficient slot.
fn slot_vertex(predictor: Predictor, sizes: &[(u64, u64)], slot: u64) -> (usize, usize) {
    let offsets = slot_offsets(predictor, sizes);
    let l = (1..offsets.len()).find(|&l| slot < offsets[l]).unwrap();
    let local = (slot - offsets[l - 1]) as usize;
    let first = if predictor.interpolating() {
        sizes[l - 1].0 as usize
    } else {
        0
    };
    (l, first + local)
}

#[test]
fn dropped_packets_change_only_their_vertices_and_those_predicted_from_them() {
    for (name, h) in hierarchies() {
        let m = h.depth() as usize;
        // Rings of each level, from the library's plain topology (not the predictors' own).
        let mut faces = vec![h.levels[0].faces.clone()];
        let mut counts = vec![h.levels[0].vertex_count];
        for l in 0..m {
            let s = split(counts[l], &faces[l]);
            counts.push(counts[l] + s.edges.len());
            faces.push(s.faces);
        }
        let topo: Vec<Topology> = (0..m)
            .map(|l| Topology::new(counts[l], &faces[l]))
            .collect();
        for predictor in PREDICTORS {
            let e = enc(&h, predictor);
            let s = Stream::parse(&e.bytes).unwrap();
            let sizes = level_sizes(counts[0] as u64, faces[0].len() as u64, m as u32);
            let (full, _) = decode_bytes(&e.bytes, &DecodeOptions::default()).unwrap();
            for j in [0, 1, s.packets.len() / 2, s.packets.len() - 1] {
                let packet = format::parse_packet(s.packets[j], &s.header, s.stream_id).unwrap();
                let carried: Vec<(usize, usize)> = packet
                    .coefficients
                    .iter()
                    .map(|c| slot_vertex(predictor, &sizes, c.id as u64))
                    .collect();
                let rest = s.packets.iter().enumerate().filter(|&(i, _)| i != j);
                let (lossy, rep) = decode(
                    &s.header,
                    s.stream_id,
                    rest.map(|(_, p)| *p),
                    0,
                    &DecodeOptions::default(),
                )
                .unwrap();
                assert_eq!(rep.packets_missing(), 1);
                // Vertices that may differ, level by level: those carried, and those whose
                // stencil (the vertex and its ring; for a new vertex the rings of its edge's
                // ends) touches one that may differ.
                let mut affected: HashSet<usize> = HashSet::new();
                for l in 1..=m {
                    let t = &topo[l - 1];
                    let prev = &affected;
                    let touched = |v: usize| {
                        prev.contains(&v)
                            || t.neighbours(v)
                                .iter()
                                .any(|&r| prev.contains(&(r as usize)))
                    };
                    let mut next: HashSet<usize> = HashSet::new();
                    for v in 0..counts[l - 1] {
                        let hit = match predictor {
                            Predictor::Butterfly => prev.contains(&v),
                            Predictor::Loop => touched(v),
                        };
                        if hit {
                            next.insert(v);
                        }
                    }
                    for (k, &[a, b]) in t.edges.iter().enumerate() {
                        if touched(a as usize) || touched(b as usize) {
                            next.insert(counts[l - 1] + k);
                        }
                    }
                    next.extend(carried.iter().filter(|c| c.0 == l).map(|c| c.1));
                    affected = next;
                }
                let changed: Vec<usize> = (0..full.positions.len())
                    .filter(|&v| full.positions[v] != lossy.positions[v])
                    .collect();
                assert!(
                    !changed.is_empty(),
                    "{name} {predictor:?} packet {j}: nothing changed"
                );
                for v in &changed {
                    assert!(
                        affected.contains(v),
                        "{name} {predictor:?} packet {j}: vertex {v} changed but depends on no dropped coefficient"
                    );
                }
                if predictor == Predictor::Butterfly {
                    // An interpolating predictor keeps a vertex where it first appears, so the
                    // vertices carried are among those that changed.
                    for &(_, v) in &carried {
                        assert!(changed.contains(&v), "{name}: carried vertex {v} unchanged");
                    }
                }
            }
        }
    }
}

#[test]
fn random_corruption_never_panics() {
    let h = Hierarchy::from_levels(&odd_hierarchy(2)).unwrap();
    for predictor in PREDICTORS {
        let e = enc(&h, predictor);
        let bytes = &e.bytes;
        let s = Stream::parse(bytes).unwrap();
        let hl = e.header_bytes;
        let p = s.header.packet_bytes;
        let (full, _) = decode_bytes(bytes, &DecodeOptions::default()).unwrap();
        // Every truncation: a cut header is an error, a cut packet is skipped.
        for len in 0..bytes.len() {
            match decode_bytes(&bytes[..len], &DecodeOptions::default()) {
                Err(_) => assert!(len < hl, "cut at {len} in the packets is an error"),
                Ok((_, rep)) => {
                    assert!(len >= hl, "cut at {len} inside the header decoded");
                    assert_eq!(rep.packets_used, (len - hl) / p);
                    assert_eq!(rep.truncated_bytes, (len - hl) % p);
                }
            }
        }
        // Single bit flips: in the header an error, in a packet exactly that packet skipped.
        let mut rng = 11;
        for _ in 0..1500 {
            let bit = (splitmix(&mut rng) % (bytes.len() as u64 * 8)) as usize;
            let mut b = bytes.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            let r = decode_bytes(&b, &DecodeOptions::default());
            if bit / 8 < hl {
                assert!(r.is_err(), "header bit {bit} flipped but decoded");
            } else {
                let (mesh, rep) = r.unwrap();
                assert_eq!(rep.packets_corrupt, 1, "bit {bit}");
                let j = (bit / 8 - hl) / p;
                let rest = s.packets.iter().enumerate().filter(|&(i, _)| i != j);
                let (want, _) = decode(
                    &s.header,
                    s.stream_id,
                    rest.map(|(_, q)| *q),
                    0,
                    &DecodeOptions::default(),
                )
                .unwrap();
                assert_eq!(mesh.positions, want.positions);
            }
        }
        // Bursts of random bytes anywhere, random lengths.
        for _ in 0..500 {
            let mut b = bytes.clone();
            let n = 1 + splitmix(&mut rng) % 40;
            for _ in 0..n {
                let i = (splitmix(&mut rng) % b.len() as u64) as usize;
                b[i] = splitmix(&mut rng) as u8;
            }
            b.truncate((splitmix(&mut rng) % (b.len() as u64 + 1)) as usize);
            let _ = decode_bytes(&b, &DecodeOptions::default());
        }
        // Random payloads behind a valid checksum: the contents are checked too.
        let mut invalid = 0;
        for _ in 0..2000 {
            let mut q: Vec<u8> = (0..p - 4).map(|_| splitmix(&mut rng) as u8).collect();
            let rank = (splitmix(&mut rng) % s.header.coefficients as u64) as u32;
            q[..4].copy_from_slice(&rank.to_le_bytes());
            q[4] = (splitmix(&mut rng) % 64) as u8;
            q[5] = 0;
            for k in &mut q[6..9] {
                *k %= 14;
            }
            let mut hasher = crc32fast::Hasher::new_with_initial(s.stream_id);
            hasher.update(&q);
            q.extend_from_slice(&hasher.finalize().to_le_bytes());
            let (mesh, rep) = decode(
                &s.header,
                s.stream_id,
                [&q[..]],
                0,
                &DecodeOptions::default(),
            )
            .unwrap();
            invalid += rep.packets_invalid;
            assert_eq!(mesh.faces, full.faces);
        }
        assert!(invalid > 0, "no random payload was found impossible");
        // Random strings: never a panic, and no header of random bytes is accepted.
        for _ in 0..500 {
            let n = (splitmix(&mut rng) % 400) as usize;
            let mut b: Vec<u8> = (0..n).map(|_| splitmix(&mut rng) as u8).collect();
            if splitmix(&mut rng).is_multiple_of(2) && n >= 6 {
                b[..6].copy_from_slice(b"SWPG\x01\x00");
            }
            assert!(decode_bytes(&b, &DecodeOptions::default()).is_err());
        }
    }
}

#[test]
fn damaged_headers_are_typed_errors() {
    let h = Hierarchy::from_levels(&odd_hierarchy(1)).unwrap();
    let e = enc(&h, Predictor::Butterfly);
    let mut b = e.bytes.clone();
    b[0] = b'X';
    assert!(matches!(
        decode_bytes(&b, &DecodeOptions::default()),
        Err(StreamError::BadMagic { .. })
    ));
    let mut b = e.bytes.clone();
    b[4] = 9;
    assert!(matches!(
        decode_bytes(&b, &DecodeOptions::default()),
        Err(StreamError::UnsupportedVersion { found: 9 })
    ));
    let mut b = e.bytes.clone();
    b[70] ^= 0x10;
    assert!(matches!(
        decode_bytes(&b, &DecodeOptions::default()),
        Err(StreamError::HeaderChecksum { .. })
    ));
    assert!(matches!(
        decode_bytes(&e.bytes[..30], &DecodeOptions::default()),
        Err(StreamError::Truncated { .. })
    ));
    let opts = DecodeOptions {
        level: Some(2),
        ..Default::default()
    };
    assert!(matches!(
        decode_bytes(&e.bytes, &opts),
        Err(StreamError::NoSuchLevel {
            asked: 2,
            levels: 1
        })
    ));
}

#[test]
fn hierarchies_that_do_not_nest_are_refused() {
    let mut levels = odd_hierarchy(2);
    levels[2].faces.swap(0, 5);
    let e = Hierarchy::from_levels(&levels).unwrap_err();
    assert!(matches!(e, StreamError::Hierarchy { .. }), "{e}");
    assert!(
        e.to_string().contains("not the subdivision of level_0"),
        "{e}"
    );
    let mut levels = odd_hierarchy(1);
    levels[1].faces.pop();
    let e = Hierarchy::from_levels(&levels).unwrap_err();
    assert!(e.to_string().contains("times a power of 4"), "{e}");
    let e = Hierarchy::from_levels(&levels[..1]).unwrap_err();
    assert!(e.to_string().contains("only level_0"), "{e}");
    // An open base (one face removed) cannot start a stream.
    let mut levels = odd_hierarchy(1);
    levels[0].faces.pop();
    let e = Hierarchy::from_levels(&levels).unwrap_err();
    assert!(e.to_string().contains("closed oriented 2-manifold"), "{e}");
}

#[test]
fn error_does_not_grow_as_the_fraction_grows() {
    let (input, levels) = ellipsoid();
    let h = Hierarchy::from_levels(levels).unwrap();
    for predictor in PREDICTORS {
        let e = enc(&h, predictor);
        let mut last: Option<(f64, f64)> = None;
        let mut first = None;
        for fraction in [0.0, 0.01, 0.03, 0.1, 0.3, 1.0] {
            let opts = DecodeOptions {
                fraction,
                ..Default::default()
            };
            let (mesh, rep) = decode_bytes(&e.bytes, &opts).unwrap();
            let d = shrinkwrap::metrics::surface_distances(input, &mesh);
            // Per-vertex error against S_m, exact.
            let vertex_rms = (mesh
                .positions
                .iter()
                .zip(&h.finest.positions)
                .map(|(p, q)| (*p - *q).length_squared())
                .sum::<f64>()
                / mesh.positions.len() as f64)
                .sqrt();
            eprintln!(
                "{predictor:?} {fraction}: {} packets, Hausdorff {:.4}% RMS {:.4}% vertex RMS {vertex_rms:.2e}",
                rep.packets_used,
                d.hausdorff * 100.0,
                d.rms * 100.0
            );
            if let Some((rms, vrms)) = last {
                assert!(
                    d.rms <= rms * 1.02,
                    "{predictor:?} {fraction}: RMS grew {rms} -> {}",
                    d.rms
                );
                assert!(
                    vertex_rms <= vrms * 1.0001,
                    "{predictor:?} {fraction}: vertex RMS grew"
                );
            }
            first.get_or_insert(d.rms);
            last = Some((d.rms, vertex_rms));
        }
        assert!(
            last.unwrap().0 < 0.5 * first.unwrap(),
            "{predictor:?}: no gain from the details"
        );
    }
}

#[test]
fn real_mesh_round_trip() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let loaded = shrinkwrap::mesh::io::read_mesh(&dir.join("spot.obj")).unwrap();
    let mut opts = Options::default();
    opts.wrap.levels = 4;
    opts.skip_metrics = true;
    let r = shrinkwrap::remesh(loaded.mesh, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    let h = Hierarchy::from_levels(&r.hierarchy.levels).unwrap();
    for predictor in PREDICTORS {
        let e = enc(&h, predictor);
        let (mesh, _) = decode_bytes(&e.bytes, &DecodeOptions::default()).unwrap();
        let bound = bound(&e);
        for (p, q) in mesh.positions.iter().zip(&h.finest.positions) {
            assert!((*p - *q).length() <= bound);
        }
        // Bytes per coefficient stay well below a raw 3 × f32 + u32 (16 bytes).
        let per = e.bytes.len() as f64 / e.coefficients as f64;
        eprintln!(
            "spot level 4 {predictor:?}: {} B, {per:.2} B per coefficient",
            e.bytes.len()
        );
        assert!(per < 6.0, "{per} bytes per coefficient");
    }
}

// ---- the command line -------------------------------------------------------------------------

fn shrinkwrap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shrinkwrap"))
}

#[test]
fn cli_encode_decode_with_loss_and_damage() {
    let dir = tempfile::tempdir().unwrap();
    let hdir = dir.path().join("h");
    std::fs::create_dir(&hdir).unwrap();
    for (k, level) in odd_hierarchy(2).iter().enumerate() {
        shrinkwrap::mesh::io::write_mesh(&hdir.join(format!("level_{k}.obj")), level).unwrap();
    }
    let swp = dir.path().join("s.swp");
    let out = shrinkwrap()
        .args(["encode", "--predictor", "loop", "--bits", "10", "-o"])
        .arg(&swp)
        .arg(&hdir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let full = dir.path().join("full.obj");
    let shuffled = dir.path().join("shuffled.obj");
    let run = |args: &[&str], output: &std::path::Path| {
        shrinkwrap()
            .arg("decode")
            .arg(&swp)
            .arg("-o")
            .arg(output)
            .args(args)
            .output()
            .unwrap()
    };
    assert!(run(&[], &full).status.success());
    assert!(
        run(&["--shuffle", "--seed", "3"], &shuffled)
            .status
            .success()
    );
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&shuffled).unwrap()
    );
    let lossy = dir.path().join("lossy.obj");
    let o = run(&["--drop", "0.3", "--seed", "1", "--level", "1"], &lossy);
    assert!(o.status.success());
    let m = shrinkwrap::mesh::io::read_mesh(&lossy).unwrap().mesh;
    assert_eq!(
        m.faces,
        split(odd_base().positions.len(), &odd_base().faces).faces
    );

    // A damaged packet: skipped, counted on stderr.
    let mut b = std::fs::read(&swp).unwrap();
    let n = b.len();
    b[n - 10] ^= 0x40;
    let damaged = dir.path().join("damaged.swp");
    std::fs::write(&damaged, &b).unwrap();
    let o = shrinkwrap()
        .arg("decode")
        .arg(&damaged)
        .arg("-o")
        .arg(dir.path().join("d.obj"))
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("skipped 1 corrupt packets"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // A damaged header: a clear error, non-zero exit, no output file.
    b[20] ^= 1;
    std::fs::write(&damaged, &b).unwrap();
    let bad_out = dir.path().join("never.obj");
    let o = shrinkwrap()
        .arg("decode")
        .arg(&damaged)
        .arg("-o")
        .arg(&bad_out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("header is damaged"), "{err}");
    assert!(!bad_out.exists());
    // Not a hierarchy: a clear error.
    let o = shrinkwrap()
        .args(["encode", "-o"])
        .arg(dir.path().join("x.swp"))
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no level_0.obj"));
}
