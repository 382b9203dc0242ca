//! End-to-end invariants of the hierarchy, on shapes built in code and on every real mesh.

mod common;

use common::*;
use shrinkwrap::base::{BaseOptions, BaseStrategy};
use shrinkwrap::kernels::CpuKernels;
use shrinkwrap::metrics::ClosestPoint;
use shrinkwrap::metrics::thickness::THIN_SHARE_NOTE;
use shrinkwrap::{Options, Remeshed, TriMesh, mesh::io, shapes};

fn run(mesh: TriMesh, levels: u32) -> Remeshed {
    let mut opts = Options::default();
    opts.wrap.levels = levels;
    shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).expect("remesh succeeds")
}

/// The invariants every run must satisfy, whatever the input.
fn check_hierarchy(name: &str, r: &Remeshed) {
    let levels = &r.hierarchy.levels;
    let f0 = levels[0].faces.len();
    let diag = r.input.diagonal();
    let on_m = ClosestPoint::new(&r.input);
    assert!(f0 >= 20, "{name}: base has {f0} faces");
    assert!(f0 <= 150, "{name}: base has {f0} faces, more than 150");
    for (k, level) in levels.iter().enumerate() {
        assert_eq!(
            level.faces.len(),
            f0 * 4usize.pow(k as u32),
            "{name}: F at level {k}"
        );
        assert_eq!(
            euler(level.positions.len(), &level.faces),
            2,
            "{name}: V-E+F at level {k}"
        );
        assert!(
            closed_and_oriented(&level.faces),
            "{name}: level {k} not closed and oriented"
        );
        assert!(
            level.signed_volume() > 0.0,
            "{name}: level {k} faces point inward"
        );
        let worst = level
            .positions
            .iter()
            .map(|&p| on_m.query(p).dist)
            .fold(0.0, f64::max);
        assert!(
            worst <= 1e-5 * diag,
            "{name}: level {k} has a vertex {:.2e} of the diagonal off M",
            worst / diag
        );
        if k > 0 {
            let prev = &levels[k - 1];
            check_nesting(
                prev.positions.len(),
                &prev.faces,
                level.positions.len(),
                &level.faces,
            )
            .unwrap_or_else(|e| panic!("{name}: nesting {}→{k}: {e}", k - 1));
        }
    }
    let finest = levels.last().unwrap();
    assert_eq!(r.param().len(), finest.positions.len());
    for (v, c) in r.param().iter().enumerate() {
        assert!(
            (c.face as usize) < f0,
            "{name}: vertex {v} in base face {}",
            c.face
        );
        let s: f64 = c.bary.iter().sum();
        assert!(
            (s - 1.0).abs() < 1e-12 && c.bary.iter().all(|&b| (0.0..=1.0).contains(&b)),
            "{name}: bary {:?}",
            c.bary
        );
    }
    assert_eq!(
        r.summary.sphere_flips, 0,
        "{name}: flipped sphere triangles"
    );
}

/// A mesh far from the origin remeshes as well as the same mesh at the origin (the run
/// recentres it for the f32 kernels), and the output comes back in the input's coordinates.
#[test]
fn a_mesh_far_from_the_origin_keeps_its_accuracy() {
    let at_origin = shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 3);
    let shift = glam::DVec3::new(1e5, -2e5, 3e5);
    let mut far = at_origin.clone();
    far.positions.iter_mut().for_each(|p| *p += shift);
    let (a, b) = (run(at_origin, 3), run(far, 3));
    check_hierarchy("far ellipsoid", &b);
    let (da, db) = (
        a.summary.distances.as_ref().unwrap(),
        b.summary.distances.as_ref().unwrap(),
    );
    eprintln!(
        "Hausdorff at the origin {:.4}%, far {:.4}%",
        da.hausdorff * 100.0,
        db.hausdorff * 100.0
    );
    assert!(
        db.hausdorff <= 1.5 * da.hausdorff,
        "{} vs {}",
        db.hausdorff,
        da.hausdorff
    );
    assert!(db.rms <= 1.5 * da.rms, "{} vs {}", db.rms, da.rms);
    let (lo, hi) = b.hierarchy.levels.last().unwrap().bounds();
    assert!(
        (0.5 * (lo + hi) - shift).length() < 0.01 * b.input.diagonal(),
        "output not in the input's frame"
    );
    let moved = shrinkwrap::remesh::recentre(&mut b.input.clone());
    assert!((moved - shift).length() < 1e-6, "recentred by {moved}");
}

/// A mesh at any scale gives the result of the same mesh at unit size, scaled: far outside
/// [1/64, 64] the run rescales it by a power of two (exact in f64 and f32) for the f32
/// kernels, whose energies overflow or underflow there, and scales the output back.
#[test]
fn a_mesh_at_any_scale_gives_the_same_result_scaled() {
    let unit = shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 3);
    let scaled = |k: i32| {
        let mut m = unit.clone();
        m.positions.iter_mut().for_each(|p| *p *= 2f64.powi(k));
        m
    };
    // The diagonal is about 4.6: a quarter of it is inside [1/64, 64] and left as it is,
    // and 2^±40 times it is brought back to that quarter.
    let quarter = run(scaled(-2), 3);
    check_hierarchy("ellipsoid / 4", &quarter);
    for k in [-40, 40] {
        let r = run(scaled(k), 3);
        check_hierarchy(&format!("ellipsoid × 2^{k}"), &r);
        let back = 2f64.powi(k + 2);
        for (level, (a, b)) in quarter
            .hierarchy
            .levels
            .iter()
            .zip(&r.hierarchy.levels)
            .enumerate()
        {
            assert_eq!(a.faces, b.faces, "2^{k}, level {level}");
            assert!(
                a.positions
                    .iter()
                    .zip(&b.positions)
                    .all(|(p, q)| *p * back == *q),
                "2^{k}, level {level}: not the quarter-size result scaled"
            );
        }
        let (dq, dr) = (
            quarter.summary.distances.as_ref().unwrap(),
            r.summary.distances.as_ref().unwrap(),
        );
        assert_eq!(dq.hausdorff, dr.hausdorff, "2^{k}");
        assert_eq!(
            dq.diagonal * back,
            dr.diagonal,
            "2^{k}: diagonal in input units"
        );
        assert_eq!(
            r.input.positions,
            scaled(k).positions,
            "2^{k}: input comes back"
        );
    }
}

/// A mesh of a few faces still gets a small base with equal cells: its faces are sampled
/// finely enough for the cell areas (one sample per face grew a cube's base to the 128-face
/// cap with cells far from equal).
#[test]
fn a_coarse_mesh_gets_equal_base_cells() {
    let r = run_with(cube(), 2, BaseStrategy::Grow, None);
    check_hierarchy("cube", &r);
    let s = &r.summary;
    eprintln!(
        "cube: base {} faces, cell CV {:.3}, patch CV {:.3}",
        s.base_faces, s.base_cell_area_cv, s.patch_area_cv
    );
    assert_equal_base_cells(s);
    assert!(s.patch_area_cv < 0.35, "{}", s.patch_area_cv);
}

/// The base stopped growing because its cells are near equal, not at the face limit.
fn assert_equal_base_cells(s: &shrinkwrap::remesh::Summary) {
    let opts = BaseOptions::default();
    assert!(s.base_faces < opts.max_faces, "grew to {}", s.base_faces);
    assert!(
        s.base_cell_area_cv <= opts.cv_target,
        "{}",
        s.base_cell_area_cv
    );
}

/// An elongated mesh gets a small base with equal cells: on a 20:1 ellipsoid the growth with
/// Delaunay flips kept its cells unequal up to the 128-face cap (cell-area CV 0.55), and the
/// base is grown again without flips (`base::build`); the run says so in a note and the
/// report.
#[test]
fn an_elongated_mesh_gets_equal_base_cells() {
    let mesh = shapes::ellipsoid(glam::DVec3::new(20.0, 1.0, 1.0), 4);
    let r = run_with(mesh, 3, BaseStrategy::Grow, None);
    check_hierarchy("20:1 ellipsoid", &r);
    let s = &r.summary;
    eprintln!(
        "20:1 ellipsoid: base {} faces, cell CV {:.3} (grown with flips: {:?}), patch CV {:.3}",
        s.base_faces, s.base_cell_area_cv, s.base_flipped_cv, s.patch_area_cv
    );
    assert_equal_base_cells(s);
    let flipped = s.base_flipped_cv.expect("grown again without flips");
    assert!(flipped > BaseOptions::default().cv_target, "{flipped}");
    assert!(
        s.notes
            .iter()
            .any(|n| n.contains("grown without Delaunay flips")),
        "{:?}",
        s.notes
    );
}

/// The rim of a plate 0.2% thick lies along the input's edges, between its vertices: with
/// the coverage bound on the vertices alone, every base's result cuts the rim by more than
/// the Hausdorff goal, and the second opinion that keeps points along the long edges covered
/// too (`WrapOptions::cover_edges`) meets it (measured: 1.17% at best → 0.69%).
#[test]
fn a_thin_plates_rim_stays_covered() {
    use shrinkwrap::remesh::{FinishedRole, HAUSDORFF_GOAL};
    let plate = shapes::ellipsoid(glam::DVec3::new(1.0, 1.0, 0.002), 4);
    let r = run(plate, 5);
    check_hierarchy("plate", &r);
    let s = &r.summary;
    let f = &s.second_opinions;
    let h = |x: &shrinkwrap::remesh::FinishedBase| x.goals.distances.expect("measured").hausdorff;
    eprintln!(
        "plate: {:?}",
        f.iter()
            .map(|x| (x.role, x.base_faces, h(x), x.kept))
            .collect::<Vec<_>>()
    );
    let covered = f.last().expect("second opinions");
    assert_eq!(covered.role, FinishedRole::Covered);
    assert!(covered.kept && s.cover_edges);
    assert!(h(covered) <= HAUSDORFF_GOAL, "{}", h(covered));
    assert_eq!(s.distances.expect("measured").hausdorff, h(covered));
    for x in &f[..f.len() - 1] {
        assert!(h(x) > HAUSDORFF_GOAL, "{:?} met the goal first", x.role);
    }
}

/// A coarse input is split flat 1-to-4 before the sphere map until it has
/// `remesh::working_faces(levels)` faces (1,000 up to level 3, 4^(levels+1) from level 4): the
/// report says how often, the input and its counts stay the original's, and every vertex of
/// every level lies on the original surface (the split leaves it unchanged); an input as
/// large is not split.
#[test]
fn a_coarse_input_is_split_flat_and_stays_on_its_surface() {
    use shrinkwrap::remesh::{MIN_WORKING_FACES, working_faces};
    assert_eq!(working_faces(2), MIN_WORKING_FACES);
    assert_eq!(working_faces(4), 1024);
    assert_eq!(working_faces(5), 4096);
    let r = run(cube(), 2);
    check_hierarchy("cube", &r);
    let s = &r.summary;
    assert_eq!((r.input.faces.len(), s.input_faces), (12, 12));
    let times = (1..)
        .find(|&k| 12usize << (2 * k) >= working_faces(2))
        .unwrap();
    assert_eq!(s.input_refined, times);
    assert!(
        s.notes.iter().any(|n| n.contains("split flat")),
        "{:?}",
        s.notes
    );
    let large = shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 4);
    assert!(large.faces.len() >= working_faces(1));
    assert_eq!(run(large, 1).summary.input_refined, 0);
}

/// The base coordinates of S_m reproduce its connectivity: evaluating the parameterization on
/// the base mesh's own vertices gives, for vertices that were base vertices, their corner.
#[test]
fn base_vertices_sit_at_corners_of_their_base_face() {
    let r = run(shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 4), 2);
    let base = &r.hierarchy.levels[0];
    for (v, c) in r.param().iter().take(base.positions.len()).enumerate() {
        let corner = base.faces[c.face as usize]
            .iter()
            .position(|&x| x as usize == v);
        let k =
            corner.unwrap_or_else(|| panic!("base vertex {v} not a corner of its face {}", c.face));
        assert_eq!(c.bary[k], 1.0);
    }
}

#[test]
fn hierarchy_invariants_on_generated_shapes() {
    use glam::DVec3;
    let cases = [
        ("icosphere", shapes::icosphere(4)),
        ("ellipsoid", shapes::ellipsoid(DVec3::new(3.0, 1.0, 0.5), 4)),
        ("demo", shapes::demo_shape()),
        ("coil", shapes::coil(2.0, 16, 160)),
    ];
    for (name, mesh) in cases {
        let r = run(mesh, 3);
        check_hierarchy(name, &r);
    }
}

/// A CAD cylinder (caps fanned from a rim vertex into slivers) meets every goal at level 5.
/// At level 4 (split flat once, to 4,080 faces, where level 5 splits it twice) it shows why:
/// the base choice judges the Hausdorff goal on the distance predicted for the finest level
/// (`remesh::predict_hausdorff`), so the grown base, still over 1% from M at the probe level,
/// is not refused for a worse-shaped sampled one (which gave a 1st-percentile angle of 6.3°
/// and 10 faces under 5° at level 5 when the goal was judged at the probe level itself,
/// before the flat split grew with the level).
#[test]
fn cad_cylinder_meets_every_goal() {
    let mesh = shapes::cad_cylinder(256, 3.0);
    assert_eq!(mesh.faces.len(), 1020);
    for levels in [5, 4] {
        let r = run(mesh.clone(), levels);
        check_hierarchy(&format!("cad cylinder, level {levels}"), &r);
        let s = &r.summary;
        assert_eq!(s.input_refined, levels - 3, "level {levels}");
        let d = s.distances.expect("distances measured");
        assert!(
            d.hausdorff <= 0.01,
            "level {levels}: Hausdorff {}",
            d.hausdorff
        );
        assert!(d.rms <= 0.001, "level {levels}: RMS {}", d.rms);
        assert!(
            s.angles.p1_deg >= 20.0,
            "level {levels}: 1st-percentile angle {}",
            s.angles.p1_deg
        );
        assert_eq!(s.angles.below_5deg, 0, "level {levels}");
        assert_eq!(s.folded_edges, 0, "level {levels}");
        assert!(
            s.patch_area_cv <= 0.35,
            "level {levels}: patch-area CV {}",
            s.patch_area_cv
        );
        if levels == 4 {
            let chosen = s
                .base_candidates
                .iter()
                .find(|c| c.chosen)
                .expect("a base chosen");
            assert!(
                chosen.hausdorff > 0.01 && chosen.hausdorff_predicted <= 0.01,
                "the chosen base was {:.2}% from M at the probe level, predicted {:.2}%",
                100.0 * chosen.hausdorff,
                100.0 * chosen.hausdorff_predicted
            );
        }
    }
}

/// A CAD cylinder of 1,030 segments (4,116 faces, more than level 5's 4,096: fan caps and
/// side strips, each face a sliver about as long as the part) is split flat because its
/// faces are long on the sphere (`remesh::MAX_SPHERE_EXTENT`), and then meets the fidelity
/// goals at level 5; unsplit it was 6.7% from M with a patch-area CV of 1.6.
#[test]
fn a_mesh_of_long_slivers_is_split_flat_and_meets_the_fidelity_goals() {
    use shrinkwrap::remesh::{MAX_SPHERE_EXTENT, working_faces};
    let mesh = shapes::cad_cylinder(1030, 3.0);
    assert!(mesh.faces.len() >= working_faces(5));
    let r = run(mesh, 5);
    check_hierarchy("long cad cylinder", &r);
    let s = &r.summary;
    assert!(s.input_refined >= 1);
    assert!(
        s.notes.iter().any(|n| n.contains("long on the sphere")),
        "{:?}",
        s.notes
    );
    let d = s.distances.expect("distances measured");
    assert!(d.hausdorff <= 0.01, "Hausdorff {}", d.hausdorff);
    assert!(d.rms <= 0.001, "RMS {}", d.rms);
    assert!(s.patch_area_cv <= 0.35, "patch-area CV {}", s.patch_area_cv);
    // The bound is twice the edge of an equilateral triangle of a 128-face base's area.
    let edge = (4.0 * (4.0 * std::f64::consts::PI / 128.0) / 3f64.sqrt()).sqrt();
    assert!((MAX_SPHERE_EXTENT - 2.0 * edge).abs() < 1e-12);
}

/// A unit cube as CAD tools tessellate one: its top a fine 64 × 64 grid, its bottom two
/// triangles and each side fanned from its two bottom corners to the top's rim (8,454
/// faces, nearly all of them in the top, five sixths of the area in the rest).
fn cube_with_a_dense_top() -> TriMesh {
    use std::collections::HashMap;
    let n = 64;
    let mut positions = Vec::new();
    let mut index = HashMap::new();
    let mut vid = |x: f64, y: f64, z: f64| {
        let key = [x, y, z].map(|c| (c * 1e9).round() as i64);
        *index.entry(key).or_insert_with(|| {
            positions.push(glam::DVec3::new(x, y, z));
            positions.len() as u32 - 1
        })
    };
    let t = |i: usize| i as f64 / n as f64;
    let mut faces = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let a = vid(t(i), t(j), 1.0);
            let b = vid(t(i + 1), t(j), 1.0);
            let c = vid(t(i + 1), t(j + 1), 1.0);
            let d = vid(t(i), t(j + 1), 1.0);
            faces.extend([[a, b, c], [a, c, d]]);
        }
    }
    let corner = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(x, y)| vid(x, y, 0.0));
    faces.extend([
        [corner[0], corner[2], corner[1]],
        [corner[0], corner[3], corner[2]],
    ]);
    for side in 0..4 {
        let rim: Vec<u32> = (0..=n)
            .map(|k| match side {
                0 => vid(t(k), 0.0, 1.0),
                1 => vid(1.0, t(k), 1.0),
                2 => vid(1.0 - t(k), 1.0, 1.0),
                _ => vid(0.0, 1.0 - t(k), 1.0),
            })
            .collect();
        let (b0, b1) = (corner[side], corner[(side + 1) % 4]);
        for k in 0..n {
            let apex = if k < n / 2 { b0 } else { b1 };
            faces.push([apex, rim[k + 1], rim[k]]);
        }
        faces.push([b0, b1, rim[n / 2]]);
    }
    TriMesh::new(positions, faces)
}

/// A mesh whose faces are fine where it has detail and huge elsewhere (a CAD cube with a
/// densely tessellated top) is split flat because the faces holding most of its area are
/// long on the sphere, though most of its faces are short; unsplit it was 1.37% from M with
/// a patch-area CV of 2.0 at level 5.
#[test]
fn a_mesh_of_a_few_huge_faces_is_split_flat_and_meets_the_fidelity_goals() {
    let mesh = cube_with_a_dense_top();
    assert_eq!(mesh.faces.len(), 8454);
    let r = run(mesh, 5);
    check_hierarchy("cube with a dense top", &r);
    let s = &r.summary;
    assert!(s.input_refined >= 1);
    let d = s.distances.expect("distances measured");
    assert!(d.hausdorff <= 0.01, "Hausdorff {}", d.hausdorff);
    assert!(d.rms <= 0.001, "RMS {}", d.rms);
    assert!(s.patch_area_cv <= 0.35, "patch-area CV {}", s.patch_area_cv);
}

/// Random shapes, each turned, scaled (1e-3 to 1e3), moved and with its vertices renumbered,
/// keep every invariant: bumpy and dented spheres, thin ellipsoids and twisted bent bars. (A
/// longer run of the same kind, 200 shapes at level 3, found no error; the one input that
/// had failed was an ellipsoid, now in `tests/sphere.rs`.)
#[test]
fn random_shapes_keep_the_invariants() {
    use glam::{DQuat, DVec3};
    let mut rng = Rng(0x05EE_D0F5_A1E5);
    for case in 0..9 {
        let k = 3 + (case % 2) as u32;
        let mut m = match case % 3 {
            0 => {
                let mut m = shapes::icosphere(k);
                let bumps: Vec<(DVec3, f64, f64)> = (0..1 + case)
                    .map(|_| (rng.unit(), 1.5 * (rng.next() - 0.3), 0.1 + 0.4 * rng.next()))
                    .collect();
                for p in &mut m.positions {
                    let mut r = 1.0;
                    for (c, h, w) in &bumps {
                        let ang = p.normalize().dot(*c).clamp(-1.0, 1.0).acos();
                        r += h * (-(ang / w).powi(2)).exp();
                    }
                    *p *= r.max(0.2);
                }
                m
            }
            1 => shapes::ellipsoid(
                DVec3::new(1.0, 0.05 + rng.next(), 0.02 + 0.5 * rng.next()),
                k,
            ),
            _ => {
                let mut m = shapes::ellipsoid(DVec3::new(1.0, 0.3, 0.15), k);
                let (twist, bend) = (6.0 * rng.next(), 1.5 * rng.next());
                for p in &mut m.positions {
                    let mut r = DQuat::from_rotation_x(twist * p.x) * DVec3::new(0.0, p.y, p.z);
                    r.y += bend * p.x * p.x;
                    *p = DVec3::new(p.x, r.y, r.z);
                }
                m
            }
        };
        let turn = DQuat::from_axis_angle(rng.unit(), 6.3 * rng.next());
        let scale = 10f64.powf(6.0 * rng.next() - 3.0);
        let shift = rng.vec() * 3.0 * scale;
        let n = m.positions.len();
        let mut order: Vec<u32> = (0..n as u32).collect();
        shuffle(&mut order, &mut rng);
        let mut positions = vec![DVec3::ZERO; n];
        for (i, &j) in order.iter().enumerate() {
            positions[j as usize] = turn * m.positions[i] * scale + shift;
        }
        m.faces
            .iter_mut()
            .for_each(|f| *f = f.map(|v| order[v as usize]));
        m.positions = positions;
        let r = run(m, 2);
        check_hierarchy(&format!("random shape {case}"), &r);
        if !r.summary.base_candidates.is_empty() {
            check_base_choice(&format!("random shape {case}"), &r.summary);
        }
    }
}

/// With `Options::canonical_order`, a renumbered copy of a mesh (vertices permuted, faces
/// shuffled, corners rotated) gives exactly the same hierarchy as the mesh itself.
#[test]
fn canonical_order_makes_the_result_independent_of_the_numbering() {
    let mesh = shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 3);
    let mut rng = Rng(0x00C0_FFEE);
    let n = mesh.positions.len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    shuffle(&mut order, &mut rng);
    let mut positions = vec![glam::DVec3::ZERO; n];
    for (i, &j) in order.iter().enumerate() {
        positions[j as usize] = mesh.positions[i];
    }
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| {
            let mut g = f.map(|v| order[v as usize]);
            g.rotate_left((rng.next_u64() % 3) as usize);
            g
        })
        .collect();
    shuffle(&mut faces, &mut rng);
    let renumbered = TriMesh::new(positions, faces);
    let mut opts = Options::default();
    opts.wrap.levels = 3;
    opts.canonical_order = true;
    let go = |m: TriMesh| shrinkwrap::remesh(m, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    let (a, b) = (go(mesh), go(renumbered));
    check_hierarchy("canonical", &b);
    assert_same_levels(&a, &b);
    assert_eq!(a.summary.base_strategy, b.summary.base_strategy);
}

fn run_with(mesh: TriMesh, levels: u32, strategy: BaseStrategy, faces: Option<usize>) -> Remeshed {
    let mut opts = Options::default();
    opts.wrap.levels = levels;
    opts.base.strategy = strategy;
    opts.base.target_faces = faces;
    shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).expect("remesh succeeds")
}

/// Each way of building the base keeps every invariant; `sample` gives its documented size.
#[test]
fn every_base_strategy_keeps_the_invariants() {
    use glam::DVec3;
    for (name, mesh) in [
        ("ellipsoid", shapes::ellipsoid(DVec3::new(3.0, 1.0, 0.5), 4)),
        ("demo", shapes::demo_shape()),
    ] {
        for strategy in [BaseStrategy::Grow, BaseStrategy::Sample] {
            let r = run_with(mesh.clone(), 3, strategy, None);
            check_hierarchy(&format!("{name} {strategy:?}"), &r);
            assert_eq!(r.summary.base_strategy, strategy, "{name}");
            assert!(
                r.summary.base_candidates.is_empty(),
                "{name}: one candidate"
            );
            if strategy == BaseStrategy::Sample {
                assert_eq!(r.summary.base_faces, shrinkwrap::base::SAMPLED_FACES);
            }
        }
        let r = run_with(mesh, 2, BaseStrategy::Sample, Some(40));
        check_hierarchy(&format!("{name} sample 40"), &r);
        assert_eq!(r.summary.base_faces, 40);
    }
    // The icosahedron's 12 vertices are too few for a 72-face sampled base (38 vertices), but
    // it is split flat to 1,280 faces (642 vertices) before the sphere map, which gives one.
    let r = run_with(shapes::icosahedron(), 1, BaseStrategy::Sample, None);
    check_hierarchy("icosahedron sample", &r);
    assert_eq!(r.summary.input_refined, 3);
    assert_eq!(r.summary.base_strategy, BaseStrategy::Sample);
    assert_eq!(r.summary.base_faces, shrinkwrap::base::SAMPLED_FACES);
    assert!(
        !r.summary
            .notes
            .iter()
            .any(|n| n.contains("no sampled base")),
        "{:?}",
        r.summary.notes
    );
}

/// A probed candidate's `goals_met`: the Hausdorff goal judged on the distance predicted for
/// the finest level (half the probe level's per level between them), and the patch-area goal.
fn check_goals_met(name: &str, x: &shrinkwrap::remesh::BaseCandidate, levels: u32) {
    use shrinkwrap::remesh::{HAUSDORFF_GOAL, PATCH_CV_GOAL};
    assert_eq!(
        x.hausdorff_predicted,
        x.hausdorff / f64::from(1u32 << (levels - x.probe_level)),
        "{name}"
    );
    let goals =
        u32::from(x.hausdorff_predicted <= HAUSDORFF_GOAL) + u32::from(x.patch_cv <= PATCH_CV_GOAL);
    assert_eq!(x.goals_met, goals, "{name}");
}

/// The rule of `--base auto`, checked on what a run reports: the grown and the sampled
/// candidate, and a pinned probe of the winner exactly when the winner missed the patch-area
/// goal; eligibility, goals and scores as documented; the chosen one the best by that rule.
/// Returns the chosen candidate.
fn check_base_choice(
    name: &str,
    s: &shrinkwrap::remesh::Summary,
) -> shrinkwrap::remesh::BaseCandidate {
    use shrinkwrap::remesh::{HAUSDORFF_SLACK, PATCH_CV_GOAL};
    let c = &s.base_candidates;
    assert!(
        c.len() == 2 || c.len() == 3,
        "{name}: {} candidates",
        c.len()
    );
    assert_eq!(c[0].strategy, BaseStrategy::Grow, "{name}");
    assert_eq!(c[1].strategy, BaseStrategy::Sample, "{name}");
    let bound = c[0].hausdorff * HAUSDORFF_SLACK;
    for x in c {
        assert_eq!(
            x.probe_level,
            shrinkwrap::remesh::probe_level(s.levels),
            "{name}"
        );
        assert_eq!(
            x.eligible,
            std::ptr::eq(x, &c[0]) || x.hausdorff <= bound,
            "{name}"
        );
        assert!((x.shape_score - (x.p1_deg - 100.0 * x.bad_share)).abs() < 1e-12);
        assert!(x.patch_cv > 0.0 && x.patch_cv.is_finite(), "{name}");
        check_goals_met(name, x, s.levels);
    }
    let key = |x: &shrinkwrap::remesh::BaseCandidate| (x.goals_met, x.shape_score);
    let first = if c[1].eligible && key(&c[1]) > key(&c[0]) {
        &c[1]
    } else {
        &c[0]
    };
    assert!(!c[0].pinned && !c[1].pinned, "{name}");
    let expected = match c.get(2) {
        None => {
            assert!(
                first.patch_cv <= PATCH_CV_GOAL,
                "{name}: no pinned probe of {first:?}"
            );
            first
        }
        Some(p) => {
            assert!(
                first.patch_cv > PATCH_CV_GOAL,
                "{name}: pinned probe of {first:?}"
            );
            assert!(p.pinned, "{name}");
            assert_eq!(
                (p.strategy, p.base_faces),
                (first.strategy, first.base_faces),
                "{name}"
            );
            if p.eligible && p.goals_met >= first.goals_met && p.patch_cv < first.patch_cv {
                p
            } else {
                first
            }
        }
    };
    let chosen: Vec<_> = c.iter().filter(|x| x.chosen).collect();
    assert_eq!(chosen.len(), 1, "{name}");
    assert!(
        std::ptr::eq(chosen[0], expected),
        "{name}: chose {:?}, rule says {expected:?}",
        chosen[0]
    );
    check_second_opinions(name, s, expected);
    // The winner probed again with the repair after every level, which is kept when it meets
    // as many goals.
    let r = s
        .repair_probe
        .as_ref()
        .unwrap_or_else(|| panic!("{name}: no probe with the repair after every level"));
    assert_eq!(
        (r.strategy, r.base_faces, r.pinned, r.flips),
        (
            expected.strategy,
            expected.base_faces,
            expected.pinned,
            expected.flips
        ),
        "{name}"
    );
    check_goals_met(name, r, s.levels);
    assert_eq!(
        s.repair_every_level,
        r.goals_met >= expected.goals_met,
        "{name}"
    );
    assert_eq!(r.chosen, s.repair_every_level, "{name}");
    expected.clone()
}

/// What a run reports of its second opinions: none when the chosen base met every fidelity
/// goal; else the chosen base's result first, then the runner-up (another candidate) and a
/// sampled base of `LARGER_SAMPLED_FACES` faces (where the sampled candidate was smaller),
/// each finished only while the best result so far missed a goal; the one kept is the best by
/// `FinestGoals::better_than` (the first of equals), and the summary is its result.
fn check_second_opinions(
    name: &str,
    s: &shrinkwrap::remesh::Summary,
    winner: &shrinkwrap::remesh::BaseCandidate,
) {
    use shrinkwrap::remesh::{FinestGoals, FinishedRole, LARGER_SAMPLED_FACES};
    let written = s.goals();
    let f = &s.second_opinions;
    let base = |strategy, faces, pinned, flips| {
        assert_eq!(
            (s.base_strategy, s.base_faces, s.base_pinned, s.base_flips),
            (strategy, faces, pinned, flips),
            "{name}: the written base"
        );
        assert_eq!(s.output_faces, faces * 4usize.pow(s.levels), "{name}");
    };
    if f.is_empty() {
        // Every run checked here had a choice, so a runner-up to finish.
        assert_eq!(
            written.fidelity_met(),
            FinestGoals::FIDELITY,
            "{name}: missed a fidelity goal, and no other base was finished"
        );
        base(
            winner.strategy,
            winner.base_faces,
            winner.pinned,
            winner.flips,
        );
        return;
    }
    assert!(f.len() >= 2, "{name}: {f:?}");
    assert_eq!(f[0].role, FinishedRole::Chosen, "{name}");
    assert_eq!(
        (f[0].strategy, f[0].base_faces, f[0].pinned, f[0].flips),
        (
            winner.strategy,
            winner.base_faces,
            winner.pinned,
            winner.flips
        ),
        "{name}"
    );
    // The best of the results before each one finished later, first of equals.
    let best_of = |upto: usize| {
        (1..upto).fold(0, |b, j| {
            if f[j].goals.better_than(&f[b].goals) {
                j
            } else {
                b
            }
        })
    };
    for i in 1..f.len() {
        assert!(
            f[best_of(i)].goals.fidelity_met() < FinestGoals::FIDELITY,
            "{name}: base {i} was finished after a result that met every fidelity goal"
        );
        match f[i].role {
            FinishedRole::RunnerUp => {
                assert_eq!(i, 1, "{name}: the runner-up comes first");
                assert!(
                    s.base_candidates.iter().any(|c| {
                        !c.chosen && (c.strategy, c.base_faces) == (f[i].strategy, f[i].base_faces)
                    }),
                    "{name}: the runner-up {:?} is not another candidate",
                    f[i]
                );
                assert!(
                    (f[i].strategy, f[i].base_faces) != (winner.strategy, winner.base_faces),
                    "{name}: the runner-up has the winner's base"
                );
            }
            FinishedRole::LargerSampled => {
                assert!(
                    f[i + 1..].iter().all(|x| matches!(
                        x.role,
                        FinishedRole::Balanced | FinishedRole::Unflipped | FinishedRole::Covered
                    )),
                    "{name}: the larger sampled base comes last but for the balanced, unflipped and covered ones"
                );
                assert_eq!(f[i].strategy, BaseStrategy::Sample, "{name}");
                assert_eq!(f[i].base_faces, LARGER_SAMPLED_FACES, "{name}");
                assert!(
                    s.base_candidates
                        .iter()
                        .all(|c| c.strategy != BaseStrategy::Sample
                            || c.base_faces < LARGER_SAMPLED_FACES),
                    "{name}: a sampled candidate was as large"
                );
            }
            FinishedRole::Balanced => {
                assert!(
                    f[i + 1..]
                        .iter()
                        .all(|x| matches!(x.role, FinishedRole::Unflipped | FinishedRole::Covered)),
                    "{name}: the balanced base comes last but for the unflipped and covered ones"
                );
                let b = &f[best_of(i)];
                assert_eq!(
                    (f[i].strategy, f[i].base_faces, f[i].pinned, f[i].flips),
                    (b.strategy, b.base_faces, b.pinned, b.flips),
                    "{name}: the balanced base is not the best one before it"
                );
            }
            FinishedRole::Unflipped => {
                assert!(
                    i == f.len() - 1
                        || (i == f.len() - 2 && f[i + 1].role == FinishedRole::Covered),
                    "{name}: the unflipped base comes last but for the covered one"
                );
                let b = &f[best_of(i)];
                assert!(
                    b.flips > 0,
                    "{name}: unflipped, but the best before it had no flips"
                );
                assert_eq!(
                    (f[i].strategy, f[i].base_faces, f[i].pinned, f[i].flips),
                    (b.strategy, b.base_faces, b.pinned, 0),
                    "{name}: the unflipped base is not the best one before it, as built"
                );
            }
            FinishedRole::Covered => {
                assert_eq!(i, f.len() - 1, "{name}: the covered base comes last");
                let b = &f[best_of(i)];
                assert!(
                    b.goals
                        .distances
                        .is_some_and(|d| d.hausdorff > shrinkwrap::remesh::HAUSDORFF_GOAL),
                    "{name}: covered, but the best before it met the Hausdorff goal"
                );
                assert_eq!(
                    (f[i].strategy, f[i].base_faces, f[i].pinned, f[i].flips),
                    (b.strategy, b.base_faces, b.pinned, b.flips),
                    "{name}: the covered base is not the best one before it"
                );
            }
            FinishedRole::Chosen => panic!("{name}: the chosen base twice"),
        }
    }
    let kept = best_of(f.len());
    for (i, x) in f.iter().enumerate() {
        assert_eq!(x.kept, i == kept, "{name}: kept {i} of {f:?}");
    }
    let k = &f[kept];
    assert_eq!(k.goals, written, "{name}: the summary is the kept result's");
    base(k.strategy, k.base_faces, k.pinned, k.flips);
}

/// `auto` measures both candidates at the probe level, keeps, within the distance slack of the
/// grown base, the one that meets more of the fidelity goals and then the best-shaped, and
/// carries on from the probe: the result is the same hierarchy, bit for bit, as a run with the
/// chosen base alone.
#[test]
fn auto_base_choice_takes_the_best_candidate_and_resumes_exactly() {
    let mesh = shapes::demo_shape();
    let auto = run_with(mesh.clone(), 3, BaseStrategy::Auto, None);
    check_hierarchy("demo auto", &auto);
    let best = check_base_choice("demo", &auto.summary);
    assert_eq!(
        best.flips, 0,
        "this test compares with a run of the base as built, so it needs a winner without intrinsic flips"
    );
    let alone = run_alone(mesh, 3, best.strategy, best.base_faces, best.pinned, &auto);
    assert_same_levels(&auto, &alone);
}

/// A result that misses a fidelity goal is weighed against other bases, finished as well:
/// without them (`Options::skip_second_opinions`) the run writes the chosen base's result,
/// which the report gives first; when another is kept, the levels are those of a run with
/// that base alone (balanced where the balanced one is kept), bit for bit, unless it is a base
/// with intrinsic flips (a run alone would build it unflipped). At level 2 the five shapes
/// miss a fidelity goal; the first ellipsoid and the demo shape keep a larger base, one
/// twisted ellipsoid the runner-up and the other the balanced one, and the flatter ellipsoid
/// its chosen base, so each way is checked.
#[test]
fn a_result_missing_a_fidelity_goal_is_weighed_against_other_bases() {
    use glam::{DQuat, DVec3};
    use shrinkwrap::remesh::{FinestGoals, FinishedRole, PATCH_BALANCE};
    let twisted = |turns: f64| {
        let mut twisted = shapes::ellipsoid(DVec3::new(1.0, 0.3, 0.05), 3);
        for p in &mut twisted.positions {
            let mut r = DQuat::from_rotation_x(turns * p.x) * DVec3::new(0.0, p.y, p.z);
            r.y += p.x * p.x;
            *p = DVec3::new(p.x, r.y, r.z);
        }
        twisted
    };
    let mut kept_roles = Vec::new();
    let mut unflipped = 0;
    let mut finished_roles = Vec::new();
    for (name, mesh) in [
        ("ellipsoid", shapes::ellipsoid(DVec3::new(1.0, 0.5, 0.1), 3)),
        ("twisted ellipsoid", twisted(3.0)),
        ("more twisted ellipsoid", twisted(4.0)),
        ("demo", shapes::demo_shape()),
        (
            "flatter ellipsoid",
            shapes::ellipsoid(DVec3::new(1.0, 0.5, 0.05), 3),
        ),
    ] {
        let r = run(mesh.clone(), 2);
        check_hierarchy(name, &r);
        check_base_choice(name, &r.summary);
        let f = &r.summary.second_opinions;
        assert!(
            !f.is_empty(),
            "{name}: meets every fidelity goal at level 2"
        );
        let kept = f.iter().find(|x| x.kept).expect("one is kept");
        eprintln!(
            "{name}: {:?}",
            f.iter()
                .map(|x| (
                    x.role,
                    x.base_faces,
                    x.goals.distances.map(|d| d.hausdorff),
                    x.kept
                ))
                .collect::<Vec<_>>()
        );
        kept_roles.push(kept.role);
        finished_roles.extend(f.iter().map(|x| x.role));
        // The base finished without its flips is the one its way builds alone.
        for u in f.iter().filter(|x| x.role == FinishedRole::Unflipped) {
            let mut opts = Options::default();
            opts.wrap.levels = 2;
            opts.wrap.pin_base = u.pinned;
            opts.skip_second_opinions = true;
            opts.base.strategy = u.strategy;
            if u.strategy == BaseStrategy::Sample {
                opts.base.target_faces = Some(u.base_faces);
            }
            let alone =
                shrinkwrap::remesh(mesh.clone(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
            assert_eq!(
                alone.summary.goals(),
                u.goals,
                "{name}: the unflipped base is not the one built alone"
            );
            unflipped += 1;
        }

        let mut opts = Options::default();
        opts.wrap.levels = 2;
        opts.skip_second_opinions = true;
        let chosen = shrinkwrap::remesh(mesh.clone(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
        let s = &chosen.summary;
        assert!(s.second_opinions.is_empty(), "{name}");
        let goals = s.goals();
        assert_eq!(goals, f[0].goals, "{name}: the chosen base's result");
        if kept.role == FinishedRole::Chosen {
            assert_same_levels(&r, &chosen);
            continue;
        }
        // The covered base is finished as the best before it was, balanced or not.
        let made_as = if kept.role == FinishedRole::Covered {
            let before = &f[..f.len() - 1];
            let best = (1..before.len()).fold(0, |b, j| {
                if before[j].goals.better_than(&before[b].goals) {
                    j
                } else {
                    b
                }
            });
            before[best].role
        } else {
            kept.role
        };
        assert_eq!(
            r.summary.patch_balance,
            if made_as == FinishedRole::Balanced {
                PATCH_BALANCE
            } else {
                0.0
            },
            "{name}"
        );
        assert_eq!(
            r.summary.cover_edges,
            kept.role == FinishedRole::Covered,
            "{name}"
        );
        if kept.flips == 0 {
            let alone = run_alone(mesh, 2, kept.strategy, kept.base_faces, kept.pinned, &r);
            assert_same_levels(&r, &alone);
        }
        // A flipped base (intrinsic flips) is the choice's own: a run alone would build it
        // unflipped, so only an unflipped one is compared with a run alone.
        assert!(
            r.summary
                .notes
                .iter()
                .any(|n| n.contains("second opinions") && n.contains("kept")),
            "{name}: {:?}",
            r.summary.notes
        );
    }
    use FinishedRole::{Balanced, Chosen, Covered, LargerSampled, RunnerUp, Unflipped};
    assert_eq!(
        kept_roles,
        [LargerSampled, Covered, Covered, LargerSampled, Chosen],
        "the ways kept"
    );
    for role in [RunnerUp, LargerSampled, Balanced, Unflipped, Covered] {
        assert!(finished_roles.contains(&role), "{role:?} is never finished");
    }
    assert!(unflipped > 0, "no base was finished without its flips");
    // With one way of building the base there is no runner-up and no larger sampled base,
    // only the same base balanced.
    let r = run_with(shapes::demo_shape(), 2, BaseStrategy::Grow, None);
    let s = &r.summary;
    let goals = s.goals();
    assert!(goals.fidelity_met() < FinestGoals::FIDELITY, "{goals:?}");
    let roles: Vec<_> = s.second_opinions.iter().map(|f| f.role).collect();
    assert_eq!(roles, [Chosen, Balanced], "{:?}", s.second_opinions);
}

/// A run with one base alone, built by `strategy` (a sampled one with `faces` faces), pinned
/// or not, with the repair after every level and the patch balancing as `like` had them.
fn run_alone(
    mesh: TriMesh,
    levels: u32,
    strategy: BaseStrategy,
    faces: usize,
    pinned: bool,
    like: &Remeshed,
) -> Remeshed {
    let mut opts = Options::default();
    opts.wrap.levels = levels;
    opts.wrap.pin_base = pinned;
    opts.wrap.repair_every_level = like.summary.repair_every_level;
    opts.wrap.patch_balance = like.summary.patch_balance;
    opts.wrap.cover_edges = like.summary.cover_edges;
    opts.base.strategy = strategy;
    if strategy == BaseStrategy::Sample {
        opts.base.target_faces = Some(faces);
    }
    shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).unwrap()
}

/// Two runs wrote the same levels, face for face and bit for bit.
fn assert_same_levels(a: &Remeshed, b: &Remeshed) {
    let (la, lb) = (&a.hierarchy.levels, &b.hierarchy.levels);
    for (k, (x, y)) in la.iter().zip(lb).enumerate() {
        assert_eq!(x.faces, y.faces, "level {k}: faces");
        assert_eq!(x.positions, y.positions, "level {k}: positions");
    }
}

/// Fisher–Yates with the tests' generator.
fn shuffle<T>(items: &mut [T], rng: &mut Rng) {
    for i in (1..items.len()).rev() {
        items.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
    }
}

/// The demo shape (a U-bent tube ending in a thin finger) stays close to its input. The bound
/// is loose on purpose: it guards against regressions, it is not the quality goal (measured:
/// Hausdorff 0.36%, RMS 0.017% of the diagonal at level 4 with the base choice; 2.3% and
/// 0.12% with the grown base alone).
#[test]
fn demo_shape_remeshes_with_bounded_error() {
    let r = run(shapes::demo_shape(), 4);
    check_hierarchy("demo", &r);
    let d = r.summary.distances.as_ref().unwrap();
    eprintln!(
        "demo level 4: Hausdorff {:.3}% RMS {:.4}%",
        d.hausdorff * 100.0,
        d.rms * 100.0
    );
    assert!(d.hausdorff < 0.012, "Hausdorff {}", d.hausdorff);
    assert!(d.rms < 0.001, "RMS {}", d.rms);
    check_thin_parts("demo", &r.summary);
}

/// The optional sphere-domain shape optimisation keeps every invariant, and it improves the
/// angles of a stretched ellipsoid.
#[test]
fn sphere_shape_optimisation_keeps_the_invariants_and_helps_angles() {
    let mesh = shapes::ellipsoid(glam::DVec3::new(3.0, 1.0, 0.5), 4);
    let mut opts = Options::default();
    opts.wrap.levels = 3;
    opts.wrap.switch_fraction = 2.0; // stay in the sphere domain, where the option acts
    let plain = shrinkwrap::remesh(mesh.clone(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    opts.wrap.sphere_shape_sweeps = 8;
    let shaped = shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    check_hierarchy("shaped ellipsoid", &shaped);
    let (a, b) = (
        plain.summary.angles.mean_deg,
        shaped.summary.angles.mean_deg,
    );
    assert!(
        b > a,
        "mean min angle {a} without, {b} with shape optimisation"
    );
}

/// The repair after every level keeps the invariants and leaves the demo shape (a U-bent tube
/// ending in a thin finger) with fewer slivers and folds than the repair of the finest level
/// alone, for the same base.
#[test]
fn repair_after_every_level_keeps_the_invariants_and_helps_angles() {
    let mut opts = Options::default();
    opts.wrap.levels = 4;
    opts.base.strategy = BaseStrategy::Sample;
    opts.wrap.repair_every_level = false;
    let last = shrinkwrap::remesh(shapes::demo_shape(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    opts.wrap.repair_every_level = true;
    let every =
        shrinkwrap::remesh(shapes::demo_shape(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    check_hierarchy("demo, repair after every level", &every);
    let (a, b) = (&last.summary, &every.summary);
    eprintln!(
        "demo level 4, repair on the last level / every level: p1 {:.2}° / {:.2}°, under 5° {} / {}, folds {} / {}",
        a.angles.p1_deg,
        b.angles.p1_deg,
        a.angles.below_5deg,
        b.angles.below_5deg,
        a.folded_edges,
        b.folded_edges
    );
    assert!(
        b.angles.p1_deg > a.angles.p1_deg,
        "1st-percentile angle {} → {}",
        a.angles.p1_deg,
        b.angles.p1_deg
    );
    assert!(b.angles.below_5deg <= a.angles.below_5deg);
    assert!(b.folded_edges <= a.folded_edges);
}

/// The domain of each level is decided by the measured switch criterion: a level moves to the
/// surface only once enough edge projections agree, and never goes back.
#[test]
fn switch_to_the_surface_follows_the_measured_criterion() {
    let r = run(shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.8), 4), 4);
    let mut on_surface = false;
    for l in &r.summary.per_level[1..] {
        let frac = l.consistent_fraction.unwrap();
        match l.domain {
            shrinkwrap::wrap::Domain::Surface => {
                assert!(
                    on_surface || frac >= Options::default().wrap.switch_fraction,
                    "switched at {frac}"
                );
                on_surface = true;
            }
            shrinkwrap::wrap::Domain::Sphere => {
                assert!(!on_surface, "went back to the sphere");
                assert!(frac < Options::default().wrap.switch_fraction);
            }
        }
    }
    assert!(
        on_surface,
        "a smooth ellipsoid should reach the surface domain by level 4"
    );
}

#[test]
fn every_real_mesh_remeshes_to_level_5() {
    let Some(dir) = meshes_dir() else { return };
    for name in REAL_MESHES {
        let path = dir.join(name);
        let loaded = io::read_mesh(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let t = std::time::Instant::now();
        let r = run(loaded.mesh, 5);
        let s = &r.summary;
        let d = s.distances.as_ref().unwrap();
        eprintln!(
            "{name}: base {} F {} Hausdorff {:.3}% RMS {:.4}% angle min {:.1} p1 {:.1} <5°: {} folds {} patchCV {:.3} in {:.1}s {:?}",
            s.base_faces,
            s.output_faces,
            d.hausdorff * 100.0,
            d.rms * 100.0,
            s.angles.min_deg,
            s.angles.p1_deg,
            s.angles.below_5deg,
            s.folded_edges,
            s.patch_area_cv,
            t.elapsed().as_secs_f64(),
            s.per_level.iter().map(|l| l.domain).collect::<Vec<_>>(),
        );
        check_hierarchy(name, &r);
        check_base_choice(name, s);
        check_thin_parts(name, s);
        // Regression bounds, a little looser than the goals (see README "Results": the
        // Hausdorff goal of 1% is met on all eight, horse the closest at 0.94%).
        assert!(d.hausdorff < 0.0115, "{name}: Hausdorff {}", d.hausdorff);
        assert!(d.rms < 0.0015, "{name}: RMS {}", d.rms);
        // The patch-area goal (0.35) is met on all eight, scorpion the closest at 0.33.
        assert!(
            s.patch_area_cv < 0.36,
            "{name}: patch-area CV {}",
            s.patch_area_cv
        );
        // The meshes with long parts, scorpion aside: the per-level repair keeps slivers
        // and folds rare (knight 0.66% of faces under 5° and 0.87 folded edges per 1000
        // faces, armadillo 0.63% and 0.45, horse 0.35% and 0.20; before it knight had 1.7%
        // and 3.8; knight is now at 0.44% and 0.21 with its flipped base).
        if ["decimated-knight.off", "armadillo.obj", "horse.ply"].contains(&name) {
            let faces = s.output_faces as f64;
            assert!(
                (s.angles.below_5deg as f64) < 0.01 * faces,
                "{name}: {} faces under 5°",
                s.angles.below_5deg
            );
            assert!(
                (s.folded_edges as f64) < 1.5e-3 * faces,
                "{name}: {} folded edges",
                s.folded_edges
            );
        }
        if ["spot.obj", "fandisk.off", "hammer.obj", "igea.ply"].contains(&name) {
            assert!(
                s.angles.p1_deg > 20.0,
                "{name}: 1st-percentile angle {}",
                s.angles.p1_deg
            );
            assert_eq!(s.angles.below_5deg, 0, "{name}: faces under 5°");
            assert_eq!(s.folded_edges, 0, "{name}: folded edges");
        }
    }
}

/// The thin-parts figure (metrics::thickness) tells the meshes that meet the shape goals from
/// those that do not: measured at their chosen bases, spot, fandisk, hammer and igea have
/// 0.5–2.5% of their area on tubes thinner than a base patch, knight, armadillo, horse and
/// scorpion 6.8–27%. The note is printed exactly when the share reaches `THIN_SHARE_NOTE`.
fn check_thin_parts(name: &str, s: &shrinkwrap::remesh::Summary) {
    let thin = s.thin_parts.expect("measured with the distances");
    let noted = s
        .notes
        .iter()
        .any(|n| n.contains("thinner than a base patch"));
    eprintln!(
        "{name}: {:.1}% of the area on tubes thinner than a base patch; under 1% at {:?} base faces",
        100.0 * thin.area_share,
        thin.faces_for_1pct
    );
    assert_eq!(noted, thin.area_share >= THIN_SHARE_NOTE, "{name}: note");
    // The strip patches (metrics::patches) count the same slivers as the angle statistics,
    // and are noted exactly when there are slivers.
    let p = s.patch_shapes.expect("measured with the distances");
    eprintln!("{name}: patch shapes {p:?}");
    assert_eq!(
        (p.patches, p.slivers),
        (s.base_faces, s.angles.below_5deg),
        "{name}"
    );
    assert!(p.slivers_in_strips <= p.slivers && p.strips <= p.patches);
    let strip_note = s
        .notes
        .iter()
        .any(|n| n.contains("base patches that are strips"));
    assert_eq!(strip_note, p.slivers > 0, "{name}: strip note");
    if s.base_faces <= 150 {
        assert!(
            thin.area_share_150 <= thin.area_share,
            "{name}: share at 150 faces"
        );
    }
    let shaped = s.angles.p1_deg >= 20.0 && s.angles.below_5deg == 0 && s.folded_edges == 0;
    if shaped {
        assert!(!noted, "{name} meets the shape goals, yet is noted as thin");
    } else {
        assert!(
            noted,
            "{name} misses the shape goals, yet is not noted as thin"
        );
        let n = thin.faces_for_1pct.unwrap_or(usize::MAX);
        assert!(n > s.base_faces, "{name}: under 1% already at {n}");
    }
}

/// The finest level is snapped onto M's corners (`wrap::snap`): without it the relaxation
/// cuts the corners of a cube by about an edge of S, and the Hausdorff distance peaks there.
#[test]
fn snapping_puts_vertices_on_the_corners_of_a_cube() {
    let cube = common::cube();
    let mut opts = Options::default();
    opts.wrap.levels = 3;
    let snapped = shrinkwrap::remesh(cube.clone(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    opts.wrap.snap = false;
    let plain = shrinkwrap::remesh(cube.clone(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    check_hierarchy("cube, snapped", &snapped);
    let diag = cube.diagonal();
    // Distance from each corner of the cube to the nearest vertex of the finest level.
    let gaps = |r: &Remeshed| -> Vec<f64> {
        let fine = r.hierarchy.levels.last().unwrap();
        cube.positions
            .iter()
            .map(|c| {
                let d = fine.positions.iter().map(|p| (*p - *c).length());
                d.fold(f64::INFINITY, f64::min) / diag
            })
            .collect()
    };
    let (with, without) = (gaps(&snapped), gaps(&plain));
    eprintln!("cube level 3, corner gaps (of the diagonal) snapped {with:?}, not {without:?}");
    // The corners cut by more than the coverage bound (0.003 of the diagonal) and a third are
    // hit; none is left farther from S than without the snap.
    let cut = |g: f64| g > 0.004;
    assert!(
        without.iter().filter(|&&g| cut(g)).count() >= 4,
        "too few corners were cut: {without:?}"
    );
    for (w, o) in with.iter().zip(&without) {
        assert!(
            if cut(*o) { *w < 1e-6 } else { *w <= o * 1.1 },
            "corners not hit: {with:?}, without the snap {without:?}"
        );
    }
    let last = snapped.hierarchy.stats.last().unwrap();
    assert!(last.snapped >= 8, "{} snapped", last.snapped);
    assert!(snapped.summary.snap && !plain.summary.snap);
    assert_eq!(plain.hierarchy.stats.last().unwrap().snapped, 0);
    let (a, b) = (&plain.summary, &snapped.summary);
    let (ha, hb) = (
        a.distances.as_ref().unwrap().hausdorff,
        b.distances.as_ref().unwrap().hausdorff,
    );
    assert!(hb < ha, "Hausdorff {ha} → {hb}");
    assert!(b.angles.below_5deg <= a.angles.below_5deg);
    assert!(b.folded_edges <= a.folded_edges);
}

/// The coil of the README's stress shapes (3 turns of a thin tube): a snap once pulled a
/// corner of S5 across the gap between two turns, 0.55 of a unit where its edges were 0.035
/// long, and S5's faces there were 1.33% of the diagonal from M. A snap may move a vertex at
/// most `wrap::MAX_JUMP` mean edge lengths; the snap still acts there.
#[test]
fn snapping_does_not_bridge_the_turns_of_a_coil() {
    let coil = shapes::coil(3.0, 24, 380);
    let mut opts = Options::default();
    opts.wrap.levels = 5;
    // Its patch-area CV misses the goal (long strips wind along the tube), which would
    // finish other bases too; the chosen base is what this test is about.
    opts.skip_second_opinions = true;
    let r = shrinkwrap::remesh(coil, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    check_hierarchy("coil", &r);
    let d = r.summary.distances.as_ref().unwrap();
    let snapped = r.hierarchy.stats.last().unwrap().snapped;
    eprintln!(
        "coil level 5: S5 to M {:.3}%, M to S5 {:.3}%, {snapped} snapped",
        100.0 * d.hausdorff_cand_to_ref,
        100.0 * d.hausdorff_ref_to_cand
    );
    assert!(
        d.hausdorff_cand_to_ref < 0.01,
        "S5 to M {}",
        d.hausdorff_cand_to_ref
    );
    assert!(d.hausdorff < 0.01, "Hausdorff {}", d.hausdorff);
    assert!(snapped > 0);
}

/// `WrapOptions::pin_base`: the vertices of S0 stay where the base stage put them on every
/// level, the surface-domain levels and the repair included.
#[test]
fn pinned_base_vertices_hold_on_every_level() {
    let mut opts = Options::default();
    opts.wrap.levels = 4;
    opts.wrap.pin_base = true;
    opts.base.strategy = BaseStrategy::Grow;
    let mesh = shapes::demo_shape();
    let r = shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    check_hierarchy("demo, pinned", &r);
    assert!(r.summary.base_pinned);
    let stats = &r.hierarchy.stats;
    assert!(
        stats
            .iter()
            .any(|s| s.domain == shrinkwrap::wrap::Domain::Surface),
        "no surface-domain level: {:?}",
        stats.iter().map(|s| s.domain).collect::<Vec<_>>()
    );
    let base = &r.hierarchy.levels[0].positions;
    for (k, level) in r.hierarchy.levels.iter().enumerate() {
        let moved = (0..base.len())
            .filter(|&v| level.positions[v] != base[v])
            .count();
        assert_eq!(moved, 0, "level {k}: {moved} base vertices moved");
    }
}

/// A run whose memory estimate exceeds the limit is refused, before its finest levels are
/// built, with the levels that would fit; within the limit it runs.
#[test]
fn a_run_over_the_memory_limit_is_refused_with_the_levels_that_fit() {
    use shrinkwrap::{Error, memory};
    let mesh = shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 3);
    let input_faces = mesh.faces.len();
    let levels = 4;
    let plain = run(mesh.clone(), levels);
    let base_faces = plain.summary.base_faces;
    // Room for level 2 but not level 3.
    let room = (memory::estimate(input_faces, base_faces, 2)
        + memory::estimate(input_faces, base_faces, 3))
        / 2.0;
    let mut opts = Options {
        memory_limit: Some(room as u64),
        ..Options::default()
    };
    opts.wrap.levels = levels;
    let e = match shrinkwrap::remesh(mesh.clone(), &opts, &CpuKernels, &|_, _, _| {}) {
        Err(e) => e,
        Ok(_) => panic!("a run over the limit was not refused"),
    };
    let Error::TooLarge {
        fits, given, faces, ..
    } = &e
    else {
        panic!("wrong error: {e}")
    };
    assert_eq!(*fits, Some(2));
    assert!(*given);
    assert_eq!(*faces, base_faces as u64 * 4u64.pow(levels));
    assert_eq!(e.kind(), "too_large");
    let msg = e.to_string();
    assert!(
        msg.contains("use --levels 2 or fewer") && msg.contains("--memory-limit"),
        "{msg}"
    );
    // With room for every level, the same run goes through and gives the same result.
    opts.memory_limit = Some(memory::estimate(input_faces, base_faces, levels) as u64 + 1);
    let r = shrinkwrap::remesh(mesh, &opts, &CpuKernels, &|_, _, _| {}).unwrap();
    assert_eq!(r.finest().positions, plain.finest().positions);
    // Above the input's share, the estimate grows with the output: fourfold per level.
    let e = |l| memory::estimate(input_faces, base_faces, l) - memory::estimate(input_faces, 0, 0);
    assert!((e(4) / e(3) - 4.0).abs() < 1e-9, "{} {}", e(3), e(4));
}
