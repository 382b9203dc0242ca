//! Tests of the distance and shape metrics.

mod common;
use common::Rng;

use glam::DVec3;
use shrinkwrap::TriMesh;
use shrinkwrap::kernels::bvh::MeshBvh;
use shrinkwrap::metrics::patches::{STRIP_RATIO, patch_ratios};
use shrinkwrap::metrics::{
    ClosestPoint, DistanceOptions, ThinParts, angle_stats, coefficient_of_variation, folded_edges,
    strip_report, surface_distances, surface_distances_with,
};
use shrinkwrap::shapes::{demo_shape, demo_shape_with, ellipsoid, icosahedron, icosphere};
use std::path::PathBuf;
use std::time::Instant;

fn scaled(m: &TriMesh, s: f64) -> TriMesh {
    TriMesh::new(
        m.positions.iter().map(|p| *p * s).collect(),
        m.faces.clone(),
    )
}

/// The unit icosphere with a smooth outward Gaussian bump of `height` at the +z pole.
fn bumped_sphere(k: u32, height: f64, width: f64) -> TriMesh {
    let mut m = icosphere(k);
    for p in &mut m.positions {
        let ang = p.z.clamp(-1.0, 1.0).acos();
        *p *= 1.0 + height * (-(ang / width).powi(2)).exp();
    }
    m
}

fn check_against_brute_force(m: &TriMesh, points: usize, seed: u64) {
    let cp = ClosestPoint::new(m);
    let diag = m.diagonal();
    let (lo, hi) = m.bounds();
    let mut rng = Rng(seed);
    for i in 0..points {
        let p = if i % 4 == 3 {
            // Anywhere in (a box twice the size of) the bounding box.
            0.5 * (lo + hi) + rng.vec() * (hi - lo)
        } else {
            // Near the surface.
            m.positions[(rng.next() * m.positions.len() as f64) as usize] + rng.vec() * 0.05 * diag
        };
        let fast = cp.query(p);
        let slow = cp.query_brute_force(p);
        assert!(
            (fast.dist - slow.dist).abs() <= 1e-12,
            "point {p}: bvh {} (face {}) vs brute force {} (face {})",
            fast.dist,
            fast.face,
            slow.dist,
            slow.face
        );
        // The hit is consistent: on its face, at its distance.
        let [a, b, c] = m.corners(fast.face as usize);
        let q = a * fast.bary[0] + b * fast.bary[1] + c * fast.bary[2];
        assert!((q - fast.point).length() <= 1e-12 * diag);
        assert!(((p - fast.point).length() - fast.dist).abs() <= 1e-12 * diag);
        assert!(
            fast.bary
                .iter()
                .all(|&w| (-1e-12..=1.0 + 1e-12).contains(&w))
        );
        assert!((fast.bary.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // A hint (even a poor one) does not change the answer.
        let hinted = cp.query_with_hint(p, Some(i as u32 % m.faces.len() as u32));
        assert!((hinted.dist - slow.dist).abs() <= 1e-12);
    }
}

#[test]
fn closest_point_matches_brute_force_on_icosphere() {
    check_against_brute_force(&icosphere(3), 3000, 0x1234_5678);
}

#[test]
fn closest_point_matches_brute_force_on_demo_shape() {
    check_against_brute_force(&demo_shape(), 1500, 0x9abc_def0);
}

#[test]
fn closest_point_on_a_single_triangle_and_its_regions() {
    let m = TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]);
    let cp = ClosestPoint::new(&m);
    let h = cp.query(DVec3::new(0.25, 0.25, 2.0));
    assert_eq!(h.face, 0);
    assert!(
        (h.dist - 2.0).abs() < 1e-15 && (h.point - DVec3::new(0.25, 0.25, 0.0)).length() < 1e-15
    );
    let h = cp.query(DVec3::new(-1.0, -1.0, 0.0)); // vertex region of corner 0
    assert_eq!(h.bary, [1.0, 0.0, 0.0]);
    let h = cp.query(DVec3::new(1.0, 1.0, 0.0)); // edge region of edge 1-2
    assert!((h.point - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-15);
    assert!((h.bary[1] - 0.5).abs() < 1e-15 && h.bary[0] == 0.0);
}

#[test]
fn distance_of_a_mesh_to_itself_is_zero() {
    for m in [icosphere(4), demo_shape()] {
        let d = surface_distances(&m, &m);
        assert!(d.hausdorff < 1e-12 && d.rms < 1e-12, "{d:?}");
        assert!((d.diagonal - m.diagonal()).abs() == 0.0);
    }
}

#[test]
fn sphere_against_scaled_sphere() {
    let a = icosphere(5);
    let b = scaled(&a, 1.01);
    let d = surface_distances(&a, &b);
    eprintln!("sphere vs 1.01 sphere: {d:?}");
    let expect = 0.01 / a.diagonal();
    // Vertices move by exactly 0.01; the faces' planes by 0.01 times their distance to the
    // origin (≥ 0.9996 for this icosphere), so both one-sided values are ≈ 0.01.
    for h in [
        d.hausdorff,
        d.hausdorff_ref_to_cand,
        d.hausdorff_cand_to_ref,
    ] {
        assert!((h / expect - 1.0).abs() < 0.003, "{h} vs {expect}");
    }
    for r in [d.rms, d.rms_ref_to_cand, d.rms_cand_to_ref] {
        assert!((r / expect - 1.0).abs() < 0.003, "{r} vs {expect}");
    }
    assert!(d.hausdorff <= expect * 1.0000001);
    // Symmetric in the sense of the definition: swapping swaps the one-sided values
    // (the diagonal changes by the factor 1.01).
    let e = surface_distances(&b, &a);
    assert!((e.hausdorff_ref_to_cand * 1.01 - d.hausdorff_cand_to_ref).abs() < 1e-3 * expect);
}

#[test]
fn one_sided_distances_of_a_bump() {
    let a = icosphere(5);
    let b = bumped_sphere(5, 0.4, 0.15);
    let d = surface_distances(&a, &b);
    eprintln!("sphere vs bumped sphere: {d:?}");
    let diag = d.diagonal;
    // The bump's top is 0.4 above the sphere: the candidate -> reference side sees it fully.
    assert!((d.hausdorff_cand_to_ref * diag - 0.4).abs() < 2e-3, "{d:?}");
    // From the reference the bump's flanks are closer than its height.
    assert!(
        d.hausdorff_ref_to_cand < 0.65 * d.hausdorff_cand_to_ref,
        "{d:?}"
    );
    assert_eq!(d.hausdorff, d.hausdorff_cand_to_ref);
    assert!(d.rms_cand_to_ref > d.rms_ref_to_cand);
    let r2 = (d.rms_ref_to_cand.powi(2) + d.rms_cand_to_ref.powi(2)) / 2.0;
    assert!((d.rms - r2.sqrt()).abs() < 1e-15);
    // More samples give (nearly) the same answer.
    let e = surface_distances_with(
        &a,
        &b,
        &DistanceOptions {
            samples_per_side: 400_000,
            seed: 7,
        },
    );
    assert!((e.rms / d.rms - 1.0).abs() < 0.02, "{d:?} vs {e:?}");
    assert!(
        (e.hausdorff / d.hausdorff - 1.0).abs() < 0.01,
        "{d:?} vs {e:?}"
    );
}

#[test]
fn distances_of_a_100k_face_pair_are_fast() {
    let a = demo_shape_with(20);
    let b = demo_shape_with(18);
    let t = Instant::now();
    let d = surface_distances(&a, &b);
    let secs = t.elapsed().as_secs_f64();
    eprintln!(
        "{} vs {} faces: {:.3} s on {} threads, {d:?}",
        a.faces.len(),
        b.faces.len(),
        secs,
        rayon::current_num_threads()
    );
    assert!(d.hausdorff < 0.01 && d.hausdorff > 0.0);
    // Generous: the machine is shared.
    assert!(secs < 10.0, "{secs} s");
}

#[test]
fn angle_stats_of_icosahedron_and_a_sliver() {
    let s = angle_stats(&icosahedron());
    assert!((s.min_deg - 60.0).abs() < 1e-9, "{s:?}");
    assert!((s.p1_deg - 60.0).abs() < 1e-9 && (s.mean_deg - 60.0).abs() < 1e-9);
    assert_eq!(s.below_5deg, 0);

    let mut m = icosahedron();
    let [a, b] = [m.positions[0], m.positions[11]];
    let n = (a + b).normalize();
    m.positions.push(0.5 * (a + b) + n * 0.02); // 2% of the edge length off the edge
    m.faces.push([0, 12, 11]);
    let s = angle_stats(&m);
    eprintln!("with a sliver: {s:?}");
    assert_eq!(s.below_5deg, 1);
    assert!(s.min_deg < 5.0 && s.max_deg > 170.0);
    // numpy's percentile: position 0.01·(21 − 1) = 0.2 between the sliver and the next one.
    let sliver = s.min_deg;
    assert!(
        (s.p1_deg - (sliver + 0.2 * (60.0 - sliver))).abs() < 1e-9,
        "{s:?}"
    );
}

#[test]
fn folded_edges_counts_folds_only() {
    // A closed flat double sheet: every edge is a 180° fold.
    let sheet = TriMesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        vec![[0, 1, 2], [0, 2, 1]],
    );
    assert_eq!(folded_edges(&sheet, -0.5), 3);
    // Two triangles folded onto each other across one edge (the other edges are boundary).
    let fold = TriMesh::new(
        vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::new(0.5, 0.8, 0.05),
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(folded_edges(&fold, -0.5), 1);
    // Unfolded: the same with the second triangle on the other side of the edge.
    let flat = TriMesh::new(
        vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::new(0.5, -0.8, 0.05),
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(folded_edges(&flat, -0.5), 0);
    assert_eq!(folded_edges(&icosphere(3), -0.5), 0);
    assert_eq!(folded_edges(&demo_shape(), -0.5), 0);
    // The icosahedron's dihedral angle: normals meet at ≈ 41.8°, dot ≈ 0.745.
    assert_eq!(folded_edges(&icosahedron(), 0.8), 30);
    assert_eq!(folded_edges(&icosahedron(), 0.7), 0);
}

#[test]
fn coefficient_of_variation_is_population_std_over_mean() {
    assert_eq!(coefficient_of_variation(&[2.0, 2.0, 2.0]), 0.0);
    assert!((coefficient_of_variation(&[1.0, 3.0]) - 0.5).abs() < 1e-15);
    assert!((coefficient_of_variation(&[1.0, 2.0, 3.0, 4.0]) - 1.25f64.sqrt() / 2.5).abs() < 1e-15);
    assert_eq!(coefficient_of_variation(&[]), 0.0);
}

// --- cross-check against shared/tools/quality.py ------------------------------------------

fn quality_py() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let candidates = [
        std::env::var_os("SHRINKWRAP_QUALITY_PY").map(PathBuf::from),
        Some(root.join("shared/tools/quality.py")),
        Some(root.join("../shared/tools/quality.py")),
    ];
    let script = candidates.into_iter().flatten().find(|p| p.is_file())?;
    let ok = std::process::Command::new("python3")
        .args(["-c", "import numpy, trimesh, rtree"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    ok.then_some(script)
}

fn write_obj(path: &std::path::Path, m: &TriMesh) {
    use std::fmt::Write;
    let mut s = String::new();
    for p in &m.positions {
        writeln!(s, "v {:.17e} {:.17e} {:.17e}", p.x, p.y, p.z).unwrap();
    }
    for f in &m.faces {
        writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1).unwrap();
    }
    std::fs::write(path, s).unwrap();
}

fn json_f64(text: &str, key: &str) -> f64 {
    let at = text
        .find(&format!("\"{key}\":"))
        .unwrap_or_else(|| panic!("{key} missing"));
    let rest = &text[at + key.len() + 3..];
    let end = rest.find([',', '\n', '}']).unwrap();
    rest[..end].trim().parse().unwrap()
}

/// Runs only where python3 with numpy, trimesh and rtree is installed (and quality.py is
/// found); otherwise it says so and passes.
#[test]
fn agrees_with_quality_py() {
    let Some(script) = quality_py() else {
        eprintln!("skipped: quality.py or its python deps (numpy, trimesh, rtree) not available");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("bump", icosphere(4), bumped_sphere(4, 0.2, 0.3)),
        ("demo", demo_shape(), demo_shape_with(6)),
    ];
    for (name, a, b) in cases {
        let (pa, pb) = (dir.path().join("a.obj"), dir.path().join("b.obj"));
        write_obj(&pa, &a);
        write_obj(&pb, &b);
        let out = std::process::Command::new("python3")
            .arg(&script)
            .args([&pa, &pb])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        let d = surface_distances(&a, &b);
        let s = angle_stats(&b);
        let py = |k: &str| json_f64(&text, k);
        eprintln!(
            "{name}: hausdorff {:.6e} (py {:.6e}), in2out {:.6e} ({:.6e}), out2in {:.6e} ({:.6e}), \
             rms {:.6e} ({:.6e}), rms_in2out {:.6e} ({:.6e}), rms_out2in {:.6e} ({:.6e}), \
             min angle {:.4} ({:.4}), p1 {:.4} ({:.4}), mean {:.4} ({:.4}), max {:.4} ({:.4})",
            d.hausdorff,
            py("hausdorff"),
            d.hausdorff_ref_to_cand,
            py("hausdorff_in2out"),
            d.hausdorff_cand_to_ref,
            py("hausdorff_out2in"),
            d.rms,
            py("rms"),
            d.rms_ref_to_cand,
            py("rms_in2out"),
            d.rms_cand_to_ref,
            py("rms_out2in"),
            s.min_deg,
            py("min_angle_min"),
            s.p1_deg,
            py("min_angle_p1"),
            s.mean_deg,
            py("min_angle_mean"),
            s.max_deg,
            py("max_angle_max"),
        );
        assert!((d.diagonal - py("diag")).abs() < 1e-12 * d.diagonal);
        // Hausdorff: both include all vertices; the maxima come from different random samples.
        assert!((d.hausdorff / py("hausdorff") - 1.0).abs() < 0.03);
        assert!((d.rms / py("rms") - 1.0).abs() < 0.03);
        assert!((d.rms_ref_to_cand / py("rms_in2out") - 1.0).abs() < 0.05);
        assert!((d.rms_cand_to_ref / py("rms_out2in") - 1.0).abs() < 0.05);
        assert!((s.min_deg - py("min_angle_min")).abs() < 1e-6);
        assert!((s.p1_deg - py("min_angle_p1")).abs() < 1e-6);
        assert!((s.mean_deg - py("min_angle_mean")).abs() < 1e-6);
        assert!((s.max_deg - py("max_angle_max")).abs() < 1e-6);
    }
}

/// The quick vertex estimate used to compare candidate bases: zero for a mesh against itself,
/// never above the full sampled Hausdorff distance (its points are a subset of those), and
/// close to it for a coarse sphere against a fine one (the analytic gap of a chord mesh).
#[test]
fn vertex_hausdorff_is_a_lower_estimate_close_to_the_full_one() {
    use shrinkwrap::metrics::vertex_hausdorff;
    let fine = icosphere(5);
    let cp = ClosestPoint::new(&fine);
    assert!(vertex_hausdorff(&fine, &cp, &fine) < 1e-12);
    let bump = bumped_sphere(5, 0.3, 0.3);
    let cp_bump = ClosestPoint::new(&bump);
    for coarse in [icosphere(2), icosphere(3), scaled(&icosphere(4), 1.02)] {
        let quick = vertex_hausdorff(&bump, &cp_bump, &coarse);
        let full = surface_distances(&bump, &coarse).hausdorff;
        assert!(
            quick <= full * (1.0 + 1e-9),
            "quick {quick} above full {full}"
        );
        assert!(quick >= 0.8 * full, "quick {quick} far below full {full}");
    }
}

/// Thin parts (metrics::thickness) of M, through a BVH of its own faces.
fn thin_parts(m: &TriMesh) -> ThinParts {
    let verts = m.positions.iter().map(|&p| common::to4(p)).collect();
    ThinParts::measure(m, &MeshBvh::new(verts, &m.faces))
}

#[test]
fn shape_diameter_of_a_sphere_and_a_plate() {
    // A sphere of radius 2: every ray's chord is 4 cos(tilt), so the median is 4 cos 26.6°.
    let sphere = scaled(&icosphere(4), 2.0);
    let t = thin_parts(&sphere);
    let expect = 4.0 * (1.0f64 / 1.25).sqrt();
    for (f, &d) in t.diameter.iter().enumerate() {
        assert!((d - expect).abs() < 0.02 * expect, "face {f}: diameter {d}");
    }
    assert!(
        t.wraps.iter().all(|&w| w),
        "a sphere curves around its thickness"
    );
    // A flat plate 0.04 thick: away from the rim the median ray crosses it at 26.6°.
    let plate = ellipsoid(DVec3::new(1.0, 1.0, 0.02), 5);
    let t = thin_parts(&plate);
    let mut centre = 0;
    for f in 0..plate.faces.len() {
        let [a, b, c] = plate.corners(f);
        let o = (a + b + c) / 3.0;
        if o.x.hypot(o.y) < 0.3 {
            centre += 1;
            let thick = 2.0 * 0.02 * (1.0 - o.x * o.x - o.y * o.y).sqrt();
            assert!(
                (t.diameter[f] - 1.118 * thick).abs() < 0.05 * thick,
                "face {f}: diameter {} of a plate {thick} thick",
                t.diameter[f]
            );
            assert!(
                !t.wraps[f],
                "face {f}: the flat middle of a plate is no tube"
            );
        }
    }
    assert!(centre > 100, "{centre} faces in the middle of the plate");
}

#[test]
fn thin_share_finds_tubes_and_falls_with_the_base_size() {
    // A needle (a prolate ellipsoid 2 long, 0.04 thick): with a 20-face base its middle is
    // thinner than a patch; with thousands of faces only the tips are.
    let needle = ellipsoid(DVec3::new(1.0, 0.02, 0.02), 5);
    let t = thin_parts(&needle);
    let share = |n| t.share(n);
    assert!(share(20) > 0.5, "needle at 20 faces: {}", share(20));
    assert!(share(4000) < 0.05, "needle at 4000 faces: {}", share(4000));
    let mut last = 1.0;
    for n in (20..=4000).step_by(98) {
        assert!(share(n) <= last, "the share grew at {n} faces");
        last = share(n);
    }
    let n = t
        .faces_for_share(0.01)
        .expect("some base takes the needle under 1%");
    assert!(
        n.is_multiple_of(2) && share(n) < 0.01 && share(n - 2) >= 0.01,
        "{n} faces"
    );
    assert!(t.report(20).hint(20).is_some(), "a needle is reported");
    // A sphere and a plate have no thin parts at the default base sizes, and no note.
    let sphere = thin_parts(&icosphere(4));
    assert_eq!(sphere.share(20), 0.0);
    assert_eq!(sphere.faces_for_share(0.01), Some(20));
    let plate = thin_parts(&ellipsoid(DVec3::new(1.0, 1.0, 0.02), 5));
    assert!(plate.share(72) < 0.1, "plate: {}", plate.share(72));
    assert!(plate.report(72).hint(72).is_none() && sphere.report(20).hint(20).is_none());
}

/// The isoperimetric ratio of a patch, perimeter² / (12·√3 · area): exactly 1 for the
/// icosahedron's faces (a level 0, one face per patch); close to 1 for the patches of an
/// icosphere (spherical triangles, 0.845); on the icosphere stretched 8-fold along x no patch
/// is a strip yet, 14-fold the patches along the long axis are, and they hold every sliver.
#[test]
fn patch_ratios_find_the_strips_that_hold_the_slivers() {
    let ratios = patch_ratios(&icosahedron(), 20);
    assert_eq!(ratios.len(), 20);
    // Faces that do not split into equal patches give no ratios (and no strips).
    assert!(patch_ratios(&icosahedron(), 3).is_empty());
    assert_eq!(strip_report(&icosahedron(), 3).strips, 0);
    for r in &ratios {
        assert!((r - 1.0).abs() < 1e-12, "{r}");
    }
    // One patch per face of a mesh: the ratio is the triangle's own, from its sides.
    let m = ellipsoid(DVec3::new(3.0, 1.0, 0.5), 0);
    for (f, r) in patch_ratios(&m, 20).iter().enumerate() {
        let [a, b, c] = m.corners(f);
        let p = a.distance(b) + b.distance(c) + c.distance(a);
        let expected = p * p / (12.0 * 3f64.sqrt() * m.face_area(f));
        assert!((r - expected).abs() < 1e-12 * expected, "face {f}");
    }
    let sphere = icosphere(4);
    let s = strip_report(&sphere, 20);
    eprintln!("icosphere(4) over its 20 faces: {s:?}");
    assert_eq!((s.patches, s.strips, s.slivers), (20, 0, 0));
    // A spherical triangle encloses more area than a flat one of its perimeter: with the
    // icosahedron's edge angle θ = acos(1/√5) and area 4π/20, (3θ)² / (12·√3 · 4π/20) = 0.845.
    let theta = (1.0 / 5f64.sqrt()).acos();
    let spherical =
        (3.0 * theta).powi(2) / (12.0 * 3f64.sqrt() * 4.0 * std::f64::consts::PI / 20.0);
    for r in patch_ratios(&sphere, 20) {
        assert!((r - spherical).abs() < 0.005, "{r} against {spherical}");
    }
    assert!(s.note().is_none());
    let s = strip_report(&ellipsoid(DVec3::new(8.0, 1.0, 1.0), 4), 20);
    eprintln!("ellipsoid 8:1:1 over its 20 base faces: {s:?}");
    assert_eq!((s.strips, s.slivers), (0, 0), "{s:?}");
    assert!(s.ratio_max > 2.0, "{s:?}");
    let needle = ellipsoid(DVec3::new(14.0, 1.0, 1.0), 4);
    let s = strip_report(&needle, 20);
    eprintln!("ellipsoid 14:1:1 over its 20 base faces: {s:?}");
    let ratios = patch_ratios(&needle, 20);
    assert_eq!(
        s.strips,
        ratios.iter().filter(|&&r| r > STRIP_RATIO).count()
    );
    assert!(s.strips > 0 && s.strips < 20, "{s:?}");
    assert_eq!(s.slivers, angle_stats(&needle).below_5deg);
    assert!(s.slivers > 0 && s.slivers_in_strips == s.slivers, "{s:?}");
    let per = needle.faces.len() / 20;
    let in_strips = (0..needle.faces.len())
        .filter(|&f| {
            let [a, b, c] = shrinkwrap::metrics::stats::face_angles_deg(&needle, f);
            a.min(b).min(c) < 5.0 && ratios[f / per] > STRIP_RATIO
        })
        .count();
    assert_eq!(s.slivers_in_strips, in_strips);
    let note = s.note().expect("a note when there are slivers");
    assert!(
        note.contains(&format!("{} of the {} faces", in_strips, s.slivers)),
        "{note}"
    );
}
