//! The CPU references of the kernels against brute force, on shapes built in code.

mod common;
use common::{Rng, to4};

use glam::{DVec3, Vec3};
use shrinkwrap::kernels::{
    self, BvhNode, MeshBvh, NO_FACE, ProjectRay, RelaxParams, SurfacePoint, Vec4,
    relax::{MODE_SPHERE, MODE_SURFACE},
};
use shrinkwrap::{TriMesh, mesh::Topology, shapes};

#[test]
fn pod_layouts_have_the_wgsl_sizes() {
    assert_eq!(std::mem::size_of::<SurfacePoint>(), 32);
    assert_eq!(std::mem::size_of::<ProjectRay>(), 32);
    assert_eq!(std::mem::size_of::<RelaxParams>(), 16);
    assert_eq!(std::mem::size_of::<BvhNode>(), 48);
}

#[test]
fn sphere_eval_finds_the_containing_face() {
    let sphere = shapes::icosphere(4);
    // M: the sphere squashed into an ellipsoid, same connectivity.
    let surface: Vec<Vec4> = sphere
        .positions
        .iter()
        .map(|p| to4(DVec3::new(2.0 * p.x, p.y, 0.5 * p.z)))
        .collect();
    let bvh = MeshBvh::new(
        sphere.positions.iter().map(|&p| to4(p)).collect(),
        &sphere.faces,
    );
    let mut rng = Rng(7);
    let queries: Vec<Vec4> = (0..5000).map(|_| to4(rng.unit())).collect();
    let out = kernels::sphere_eval(&queries, &bvh, &surface);
    for (q, r) in queries.iter().zip(&out) {
        assert_eq!(r.hit, 1);
        let q = DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        // Brute force: the face whose three edge planes all have q on the inside.
        let f = sphere.faces[r.face as usize];
        let [a, b, c] = f.map(|i| sphere.positions[i as usize]);
        let inside = [q.dot(a.cross(b)), q.dot(b.cross(c)), q.dot(c.cross(a))];
        assert!(
            inside.iter().all(|&d| d > -1e-5),
            "query not in face {}: {inside:?}",
            r.face
        );
        // F(q) is the same barycentric combination on M.
        let (u, v) = (r.uv[0], r.uv[1]);
        let m = |i: u32| Vec3::from_slice(&surface[i as usize][..3]);
        let want = m(f[0]) * (1.0 - u - v) + m(f[1]) * u + m(f[2]) * v;
        assert!((want - Vec3::from_array(r.pos)).length() < 1e-5);
    }
}

/// A query's hint (`sphere_eval::hinted`) changes no answer: right, neighbouring, far,
/// out-of-range and absent hints give the same bits, on an icosphere and on the
/// parameterization of a shape that is not star-shaped (M' there has tiny, distorted faces),
/// for random points and for the vertices of M' (ties on edges).
#[test]
fn a_hint_changes_no_answer_of_sphere_eval() {
    use kernels::sphere_eval::hinted;
    let demo = shapes::demo_shape();
    let map = shrinkwrap::sphere::parameterize(&demo).unwrap();
    let ico = shapes::icosphere(4);
    for (what, m, sphere) in [
        ("icosphere", &ico, ico.positions.clone()),
        ("demo shape", &demo, map.points.clone()),
    ] {
        let bvh = MeshBvh::new(sphere.iter().map(|&p| to4(p)).collect(), &m.faces);
        let surface: Vec<Vec4> = m.positions.iter().map(|&p| to4(p)).collect();
        let mut rng = Rng(11);
        let mut queries: Vec<Vec4> = (0..4000).map(|_| to4(rng.unit())).collect();
        queries.extend(sphere.iter().take(500).map(|&p| to4(p)));
        let plain = kernels::sphere_eval(&queries, &bvh, &surface);
        assert!(
            plain.iter().all(|r| r.hit == 1),
            "{what}: every query finds a face"
        );
        let faces = m.faces.len() as u32;
        // The face across each face's first edge.
        let by_edge: std::collections::HashMap<[u32; 2], u32> = (0..faces)
            .flat_map(|f| {
                let t = m.faces[f as usize];
                [([t[0], t[1]], f), ([t[1], t[2]], f), ([t[2], t[0]], f)]
            })
            .collect();
        let neighbour: Vec<u32> = m.faces.iter().map(|t| by_edge[&[t[1], t[0]]]).collect();
        for (k, hint) in ["right", "neighbouring", "far", "out of range", "absent"]
            .iter()
            .enumerate()
        {
            let hinted_queries: Vec<Vec4> = queries
                .iter()
                .zip(&plain)
                .map(|(q, r)| {
                    let face = match k {
                        0 => r.face,
                        1 => neighbour[r.face as usize],
                        2 => (r.face + faces / 2) % faces,
                        3 => faces + 3,
                        _ => NO_FACE,
                    };
                    hinted(Vec3::new(q[0], q[1], q[2]), face)
                })
                .collect();
            let out = kernels::sphere_eval(&hinted_queries, &bvh, &surface);
            for (i, (a, b)) in plain.iter().zip(&out).enumerate() {
                assert_eq!(a, b, "{what}, {hint} hint, query {i}");
            }
        }
    }
}

#[test]
fn project_matches_brute_force_nearest_front_hit() {
    let mesh: TriMesh = shapes::ellipsoid(DVec3::new(2.0, 1.0, 0.7), 3);
    let verts: Vec<Vec4> = mesh.positions.iter().map(|&p| to4(p)).collect();
    let bvh = MeshBvh::new(verts, &mesh.faces);
    let normals = mesh.vertex_normals();
    let mut rng = Rng(11);
    let rays: Vec<ProjectRay> = (0..mesh.positions.len())
        .map(|v| {
            let off = (rng.next() - 0.5) * 0.2;
            let o = mesh.positions[v] + normals[v] * off;
            ProjectRay {
                origin: [o.x as f32, o.y as f32, o.z as f32, 0.3],
                dir: to4(normals[v]),
            }
        })
        .collect();
    let out = kernels::project(&rays, &bvh);
    for (ray, r) in rays.iter().zip(&out) {
        let o = Vec3::from_slice(&ray.origin[..3]);
        let d = Vec3::from_slice(&ray.dir[..3]);
        let mut best = (f32::INFINITY, NO_FACE);
        for (f, _) in mesh.faces.iter().enumerate() {
            let [a, b, c] = bvh.triangle(f as u32);
            let (t, u, v, det) = kernels::sphere_eval::intersect_triangle(o, d, a, b, c);
            if det < 0.0
                && u >= -1e-5
                && v >= -1e-5
                && u + v <= 1.0 + 1e-5
                && t.abs() <= 0.3
                && t.abs() < best.0.abs()
            {
                best = (t, f as u32);
            }
        }
        assert_eq!(r.hit, 1, "ray missed");
        assert!(
            (r.t.abs() - best.0.abs()).abs() < 1e-5,
            "t {} vs brute force {}",
            r.t,
            best.0
        );
    }
}

/// The traversal cuts each ray to the best hit so far (the visit's reach): on the demo
/// shape, whose concavities and finger put several sheets on most long rays, the nearest
/// front-facing hit must still be the same face and the same bits as a search of every face
/// (ties to the lower index), for random rays and for rays through vertices (shared edges).
#[test]
fn project_cut_to_its_best_hit_finds_what_a_search_of_every_face_finds() {
    let mesh = shapes::demo_shape();
    let verts: Vec<Vec4> = mesh.positions.iter().map(|&p| to4(p)).collect();
    let bvh = MeshBvh::new(verts, &mesh.faces);
    let (lo, hi) = mesh.bounds();
    let diag = mesh.diagonal() as f32;
    let mut rng = Rng(23);
    let mut rays: Vec<ProjectRay> = (0..3000)
        .map(|_| {
            let o = lo + (hi - lo) * (rng.vec() + 1.0) * 0.5;
            ProjectRay {
                origin: [o.x as f32, o.y as f32, o.z as f32, diag],
                dir: to4(rng.unit()),
            }
        })
        .collect();
    let normals = mesh.vertex_normals();
    rays.extend(
        mesh.positions
            .iter()
            .zip(&normals)
            .step_by(7)
            .map(|(&p, &n)| {
                let o = p + n * (0.01 * diag as f64);
                ProjectRay {
                    origin: [o.x as f32, o.y as f32, o.z as f32, diag],
                    dir: to4(-n),
                }
            }),
    );
    let out = kernels::project(&rays, &bvh);
    let mut several = 0;
    for (i, (ray, r)) in rays.iter().zip(&out).enumerate() {
        let o = Vec3::from_slice(&ray.origin[..3]);
        let d = Vec3::from_slice(&ray.dir[..3]);
        let mut best = (f32::INFINITY, NO_FACE);
        let mut hits = 0;
        for f in 0..mesh.faces.len() as u32 {
            let [a, b, c] = bvh.triangle(f);
            let (t, u, v, det) = kernels::sphere_eval::intersect_triangle(o, d, a, b, c);
            let eps = kernels::project::EDGE_EPS;
            if det < 0.0 && u >= -eps && v >= -eps && u + v <= 1.0 + eps && t.abs() <= diag {
                hits += 1;
                if t.abs() < best.0.abs() {
                    best = (t, f);
                }
            }
        }
        several += usize::from(hits >= 2);
        assert_eq!(r.face, best.1, "ray {i}: face");
        if best.1 != NO_FACE {
            assert_eq!(r.t.to_bits(), best.0.to_bits(), "ray {i}: t");
        }
    }
    assert!(
        several * 10 > rays.len(),
        "only {several} of {} rays meet two or more front-facing sheets",
        rays.len()
    );
}

#[test]
fn relax_sphere_mode_stays_on_the_sphere_and_surface_mode_is_tangential() {
    let m = shapes::icosphere(3);
    let topo = Topology::new(m.positions.len(), &m.faces);
    let fan = topo.fan(&m.faces);
    let mut rng = Rng(3);
    let pos: Vec<Vec4> = m
        .positions
        .iter()
        .map(|&p| to4((p + 0.05 * rng.unit()).normalize()))
        .collect();
    let density: Vec<f32> = (0..pos.len()).map(|_| 0.5 + rng.next() as f32).collect();
    let normals: Vec<Vec4> = pos
        .iter()
        .map(|p| to4(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64).normalize()))
        .collect();
    let mut out = Vec::new();
    let params = RelaxParams {
        vertex_count: pos.len() as u32,
        mode: MODE_SPHERE,
        alpha: 0.5,
        shape: 0.0,
    };
    kernels::relax(
        &params,
        &topo.ring_offsets,
        &topo.ring,
        &fan,
        &pos,
        &pos,
        &density,
        &normals,
        &mut out,
    );
    for p in &out {
        assert!((Vec3::from_slice(&p[..3]).length() - 1.0).abs() < 1e-6);
    }
    let params = RelaxParams {
        mode: MODE_SURFACE,
        ..params
    };
    kernels::relax(
        &params,
        &topo.ring_offsets,
        &topo.ring,
        &fan,
        &pos,
        &pos,
        &density,
        &normals,
        &mut out,
    );
    for v in 0..pos.len() {
        let step = Vec3::from_slice(&out[v][..3]) - Vec3::from_slice(&pos[v][..3]);
        let n = Vec3::from_slice(&normals[v][..3]);
        assert!(step.dot(n).abs() < 1e-6, "normal component {}", step.dot(n));
    }
    // Equal densities and alpha = 1: each vertex moves to the plain centroid of its ring.
    let ones = vec![1.0f32; pos.len()];
    let params = RelaxParams {
        alpha: 1.0,
        mode: MODE_SURFACE,
        ..params
    };
    let zero = vec![[0.0f32; 4]; pos.len()];
    kernels::relax(
        &params,
        &topo.ring_offsets,
        &topo.ring,
        &fan,
        &pos,
        &pos,
        &ones,
        &zero,
        &mut out,
    );
    for (v, moved) in out.iter().enumerate() {
        let ring = topo.neighbours(v);
        let c = ring
            .iter()
            .map(|&j| Vec3::from_slice(&pos[j as usize][..3]))
            .sum::<Vec3>()
            / ring.len() as f32;
        assert!((c - Vec3::from_slice(&moved[..3])).length() < 1e-6);
    }
}

#[test]
fn density_is_the_mean_edge_length() {
    let m = shapes::icosahedron();
    let topo = Topology::new(m.positions.len(), &m.faces);
    let pos: Vec<Vec4> = m.positions.iter().map(|&p| to4(p)).collect();
    let mut d = Vec::new();
    kernels::density(&topo.ring_offsets, &topo.ring, &pos, &mut d);
    let edge =
        (m.positions[m.faces[0][0] as usize] - m.positions[m.faces[0][1] as usize]).length() as f32;
    for x in d {
        assert!((x - edge).abs() < 1e-6);
    }
}

/// The cube [-1, 1]^3 as 12 outward triangles.
fn cube() -> TriMesh {
    let mut m = common::cube();
    m.positions
        .iter_mut()
        .for_each(|p| *p = 2.0 * *p - DVec3::ONE);
    m
}

/// The point of `mesh` at `p`, found by brute force over its faces.
fn point_on(bvh: &MeshBvh, p: Vec3) -> SurfacePoint {
    for f in 0..bvh.faces.len() as u32 {
        let [a, b, c] = bvh.triangle(f);
        let (e1, e2, d) = (b - a, c - a, p - a);
        let n = e1.cross(e2);
        if n.dot(d).abs() > 1e-6 * n.length() {
            continue;
        }
        let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let (r1, r2) = (d.dot(e1), d.dot(e2));
        let det = d11 * d22 - d12 * d12;
        let u = (d22 * r1 - d12 * r2) / det;
        let v = (d11 * r2 - d12 * r1) / det;
        if u >= -1e-6 && v >= -1e-6 && u + v <= 1.0 + 1e-6 {
            return SurfacePoint {
                pos: p.to_array(),
                face: f,
                uv: [u, v],
                t: 0.0,
                hit: 1,
            };
        }
    }
    panic!("{p} is not on the mesh");
}

#[test]
fn walk_unfolds_over_edges_and_stays_on_the_mesh() {
    let m = cube();
    let bvh = MeshBvh::new(m.positions.iter().map(|&p| to4(p)).collect(), &m.faces);
    let faces4: Vec<[u32; 4]> = bvh.faces.clone();
    let adjacency = kernels::walk::adjacency(&faces4);
    assert!(
        adjacency
            .iter()
            .all(|a| a[..3].iter().all(|&g| g != NO_FACE))
    );
    // From the centre of the top face, 2 units along +x: 1 to the edge, then 1 down the side;
    // a move within the top face; no move; across another edge; and a move with a normal
    // part.
    let cases = [
        (
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
        ),
        (
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.5, 0.25, 0.0),
            Vec3::new(0.5, 0.25, 1.0),
        ),
        (
            Vec3::new(0.2, -0.3, 1.0),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.2, -0.3, 1.0),
        ),
        // Across the edge y = -1 onto the side, 0.5 past it.
        (
            Vec3::new(0.3, 0.0, 1.0),
            Vec3::new(0.0, -1.5, 0.0),
            Vec3::new(0.3, -1.0, 0.5),
        ),
        // A displacement with a normal part: only its tangential part is walked.
        (
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.5, 0.0, 3.0),
            Vec3::new(0.5, 0.0, 1.0),
        ),
    ];
    let points: Vec<SurfacePoint> = cases.iter().map(|c| point_on(&bvh, c.0)).collect();
    let disp: Vec<Vec4> = cases.iter().map(|c| [c.1.x, c.1.y, c.1.z, 0.0]).collect();
    let out = kernels::walk::walk(&points, &disp, &bvh, &adjacency);
    for (i, (o, c)) in out.iter().zip(&cases).enumerate() {
        let got = Vec3::from_array(o.pos);
        assert!(
            (got - c.2).length() < 1e-4,
            "case {i}: walked to {got}, expected {}",
            c.2
        );
        assert_eq!(o.hit, 1, "case {i}: the walk stopped early");
        // The result is a point of its face, by its own barycentric coordinates.
        let [a, b, cc] = bvh.triangle(o.face);
        let q = a * (1.0 - o.uv[0] - o.uv[1]) + b * o.uv[0] + cc * o.uv[1];
        assert!((q - got).length() < 1e-5, "case {i}: position off its face");
    }
}

#[test]
fn walk_on_a_sphere_moves_by_the_displacement_length() {
    // On a fine icosphere, short walks along the tangent plane end about |d| away (chord and
    // arc differ by O(|d|^3)), always on the mesh.
    let m = shapes::icosphere(4);
    let bvh = MeshBvh::new(m.positions.iter().map(|&p| to4(p)).collect(), &m.faces);
    let adjacency = kernels::walk::adjacency(&bvh.faces);
    let mut rng = Rng(7);
    let mut points = Vec::new();
    let mut disp = Vec::new();
    for _ in 0..200 {
        let f = (rng.next() * bvh.faces.len() as f64) as u32 % bvh.faces.len() as u32;
        let (u, v) = (rng.next() as f32 * 0.5, rng.next() as f32 * 0.5);
        let [a, b, c] = bvh.triangle(f);
        let p = a * (1.0 - u - v) + b * u + c * v;
        points.push(SurfacePoint {
            pos: p.to_array(),
            face: f,
            uv: [u, v],
            t: 0.0,
            hit: 1,
        });
        let n = (b - a).cross(c - a).normalize();
        let r = rng.unit();
        let r = Vec3::new(r.x as f32, r.y as f32, r.z as f32);
        let t = n.cross(r).normalize() * (0.05 + 0.2 * rng.next() as f32);
        disp.push([t.x, t.y, t.z, 0.0]);
    }
    let out = kernels::walk::walk(&points, &disp, &bvh, &adjacency);
    for (i, o) in out.iter().enumerate() {
        let d = Vec3::new(disp[i][0], disp[i][1], disp[i][2]).length();
        let moved = (Vec3::from_array(o.pos) - Vec3::from_array(points[i].pos)).length();
        assert_eq!(o.hit, 1);
        assert!((o.t - d).abs() < 1e-3 * d.max(1.0), "walked {} of {d}", o.t);
        assert!(
            moved <= d * 1.001 && moved >= d * 0.95,
            "moved {moved} for {d}"
        );
        let r = Vec3::from_array(o.pos).length();
        assert!(
            (0.98..=1.0 + 1e-5).contains(&r),
            "off the icosphere: radius {r}"
        );
    }
}
