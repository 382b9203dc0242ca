//! The sampled base mesh (`base::farthest_points`, `base::sphere_hull`, `base::build_sampled`)
//! on shapes built in code.

mod common;

use common::*;
use glam::DVec3;
use shrinkwrap::base::{self, BaseOptions};
use shrinkwrap::{TriMesh, shapes, sphere};

/// Distances from `src` along the edges of `mesh` (plain Dijkstra, written independently of the
/// library's).
fn graph_distances(mesh: &TriMesh, src: usize) -> Vec<f64> {
    let n = mesh.positions.len();
    let mut nb: Vec<Vec<usize>> = vec![Vec::new(); n];
    for f in &mesh.faces {
        for k in 0..3 {
            nb[f[k] as usize].push(f[(k + 1) % 3] as usize);
            nb[f[(k + 1) % 3] as usize].push(f[k] as usize);
        }
    }
    let mut dist = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    dist[src] = 0.0;
    for _ in 0..n {
        let v = (0..n)
            .filter(|&v| !done[v])
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
            .unwrap();
        done[v] = true;
        for &w in &nb[v] {
            let d = dist[v] + (mesh.positions[w] - mesh.positions[v]).length();
            if d < dist[w] {
                dist[w] = d;
            }
        }
    }
    dist
}

#[test]
fn hull_of_random_sphere_points_is_a_valid_spherical_triangulation() {
    let mut rng = Rng(0x5eed_0042);
    for n in [4usize, 5, 12, 40, 77] {
        let pts: Vec<DVec3> = (0..n).map(|_| rng.unit()).collect();
        let Some(faces) = base::sphere_hull(&pts) else {
            // Four or five random points may all lie in a hemisphere; more never do here.
            assert!(n <= 5, "{n} points: no hull");
            continue;
        };
        assert_eq!(faces.len(), 2 * n - 4, "{n} points");
        assert!(closed_and_oriented(&faces), "{n} points: not closed");
        assert_eq!(euler(n, &faces), 2);
        for f in &faces {
            let (a, b, c) = (pts[f[0] as usize], pts[f[1] as usize], pts[f[2] as usize]);
            assert!(
                a.dot(b.cross(c)) > 0.0,
                "{n} points: face {f:?} not positive"
            );
            // Convex hull: no point above any face's plane (so it is Delaunay on the sphere).
            let nrm = (b - a).cross(c - a);
            for (i, p) in pts.iter().enumerate() {
                assert!(
                    nrm.dot(*p - a) <= 1e-12,
                    "{n} points: point {i} above face {f:?}"
                );
            }
        }
    }
}

#[test]
fn hull_refuses_points_in_a_hemisphere() {
    let mut rng = Rng(7);
    let pts: Vec<DVec3> = (0..30)
        .map(|_| {
            let p = rng.unit();
            DVec3::new(p.x, p.y, p.z.abs() + 0.05).normalize()
        })
        .collect();
    assert!(base::sphere_hull(&pts).is_none());
}

/// Farthest-point sampling in the edge-graph metric: each sample is a vertex at the largest
/// distance from the samples before it, so the samples are at least the final covering
/// radius apart.
#[test]
fn farthest_points_cover_the_mesh_evenly() {
    let mesh = shapes::ellipsoid(DVec3::new(2.0, 1.0, 0.6), 3);
    let samples = base::farthest_points(&mesh, 20);
    assert_eq!(samples.len(), 20);
    let dist: Vec<Vec<f64>> = samples
        .iter()
        .map(|&s| graph_distances(&mesh, s as usize))
        .collect();
    let cover = (0..mesh.positions.len())
        .map(|v| dist.iter().map(|d| d[v]).fold(f64::INFINITY, f64::min))
        .fold(0.0, f64::max);
    for i in 0..samples.len() {
        // Sample i is the farthest vertex from samples 0..i.
        if i > 0 {
            let from_prev = |v: usize| (0..i).map(|j| dist[j][v]).fold(f64::INFINITY, f64::min);
            let best = (0..mesh.positions.len()).map(from_prev).fold(0.0, f64::max);
            assert!(
                (from_prev(samples[i] as usize) - best).abs() <= 1e-9 * best,
                "sample {i} is not the farthest"
            );
        }
        for (j, d) in dist.iter().enumerate().take(i) {
            assert!(
                d[samples[i] as usize] >= cover * (1.0 - 1e-9),
                "samples {j} and {i} closer than the covering radius"
            );
        }
    }
}

/// The sampled base of a stretched ellipsoid: the asked face count, a valid triangulation on
/// the sphere, and its vertices are vertices of M at their own sphere points.
#[test]
fn sampled_base_is_valid_on_the_sphere() {
    for (name, mesh) in [
        ("ellipsoid", shapes::ellipsoid(DVec3::new(3.0, 1.0, 0.5), 4)),
        ("demo", shapes::demo_shape()),
    ] {
        let map = sphere::parameterize(&mesh).unwrap();
        for faces in [20usize, 72, 128] {
            let b = base::build_sampled(&mesh, &map.points, faces, &BaseOptions::default())
                .unwrap_or_else(|| panic!("{name}: no sampled base of {faces} faces"));
            assert_eq!(b.faces.len(), faces, "{name}");
            assert_eq!(b.sphere.len(), faces / 2 + 2, "{name}");
            assert!(closed_and_oriented(&b.faces), "{name}: {faces} not closed");
            assert_eq!(euler(b.sphere.len(), &b.faces), 2, "{name}");
            for f in &b.faces {
                let (a, p, c) = (
                    b.sphere[f[0] as usize],
                    b.sphere[f[1] as usize],
                    b.sphere[f[2] as usize],
                );
                assert!(
                    (p - a).cross(c - a).dot(a + p + c) > 0.0,
                    "{name}: {faces} faces, face {f:?} flipped on the sphere"
                );
            }
            for s in &b.sphere {
                assert!(
                    map.points.iter().any(|q| (*q - *s).length() == 0.0),
                    "{name}: base vertex {s} is not a vertex's sphere point"
                );
            }
        }
    }
}

/// Intrinsic Delaunay flips of a sampled base, measured on the demo shape (a U-bent tube
/// ending in a thin finger) wrapped to level 2 over it: the flipped base keeps its vertices
/// and face count, stays a closed, consistently oriented triangulation of the sphere with
/// every face positive there and every vertex on at least three edges, and wraps again.
#[test]
fn intrinsic_flips_keep_a_valid_base() {
    use shrinkwrap::kernels::CpuKernels;
    use shrinkwrap::wrap::{Surfaces, WrapOptions, Wrapping};
    let mesh = shapes::demo_shape();
    let map = sphere::parameterize(&mesh).unwrap();
    let surfaces = Surfaces::new(&mesh, &map.points);
    let built = base::build_sampled(&mesh, &map.points, 72, &BaseOptions::default()).unwrap();
    let opts = WrapOptions {
        levels: 2,
        ..WrapOptions::default()
    };
    let mut w = Wrapping::new(&CpuKernels, &surfaces, &built, &opts).unwrap();
    w.advance_to(2, &|_, _, _| {});
    let (flipped, flips) =
        base::intrinsic_flips(&built, w.finest(), 2).expect("the demo's sampled base needs flips");
    eprintln!("demo, 72-face sampled base: {flips} intrinsic flips");
    assert!(flips > 0);
    assert_eq!(flipped.sphere, built.sphere);
    assert_eq!(flipped.faces.len(), built.faces.len());
    assert_ne!(flipped.faces, built.faces);
    assert!(closed_and_oriented(&flipped.faces));
    assert_eq!(euler(flipped.sphere.len(), &flipped.faces), 2);
    let mut valence = vec![0; flipped.sphere.len()];
    for f in &flipped.faces {
        let [a, b, c] = f.map(|v| flipped.sphere[v as usize]);
        assert!(
            (b - a).cross(c - a).dot(a + b + c) > 0.0,
            "face {f:?} turned on the sphere"
        );
        for &v in f {
            valence[v as usize] += 1;
        }
    }
    assert!(
        valence.iter().all(|&v| v >= 3),
        "a vertex with fewer than three edges"
    );
    // A level that does not descend from this base is refused.
    assert!(base::intrinsic_flips(&built, w.finest(), 1).is_none());
    let mut again = Wrapping::new(&CpuKernels, &surfaces, &flipped, &opts).unwrap();
    again.advance_to(2, &|_, _, _| {});
    assert_eq!(again.finest().faces.len(), 72 * 16);
}
