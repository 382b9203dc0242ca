//! The WGSL kernels against their CPU references, and a whole remesh on both backends.
//!
//! Metric: on Mesa's lavapipe (llvmpipe), which neither fuses nor approximates, every float
//! is compared bit for bit (`to_bits`), except that +0 and -0 count as equal (lavapipe does
//! not keep the sign of a zero). On any other adapter: positions within 1e-5 of the
//! input's size, barycentric weights within 1e-5, densities within 1e-5 relative. Integers
//! (face ids, hit flags) are always exact.
//!
//! The GPU tests skip with a message when no adapter exists, and fail when `CI=true`.

mod common;
use common::{Rng, to4};

use glam::DVec3;
use shrinkwrap::gpu::{self, AdapterPolicy, Backend, GpuKernels, plan_chunks};
use shrinkwrap::kernels::{
    self, CpuKernels, Kernels, MeshBvh, ProjectRay, RelaxParams, SurfacePoint, Vec4,
    relax::{MODE_SPHERE, MODE_SURFACE},
};
use shrinkwrap::mesh::{Topology, io, validate};
use shrinkwrap::{Options, TriMesh, shapes, sphere, wrap::Surfaces};

/// The GPU backend on any adapter (software allowed), or `None` with a message; in CI a
/// missing adapter is a failure.
fn gpu() -> Option<GpuKernels> {
    match GpuKernels::request(AdapterPolicy::AllowSoftware) {
        Ok(g) => {
            eprintln!(
                "adapter: {} ({:?}); exact comparison: {}",
                g.info.name,
                g.info.device_type,
                gpu::is_lavapipe(&g.info)
            );
            Some(g)
        }
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("CI=true and no GPU adapter: {e}")
        }
        Err(e) => {
            eprintln!("skipping: {e}");
            None
        }
    }
}

/// Compares CPU and GPU outputs under the metric of the module docs.
struct Metric {
    exact: bool,
    scale: f32,
}

impl Metric {
    fn new(g: &GpuKernels, scale: f32) -> Self {
        Self {
            exact: gpu::is_lavapipe(&g.info),
            scale,
        }
    }
    fn floats(&self, what: &str, i: usize, cpu: &[f32], gpu: &[f32], tol: f32) {
        for (k, (a, b)) in cpu.iter().zip(gpu).enumerate() {
            if self.exact {
                // Bit for bit; only the sign of a zero may differ (lavapipe does not keep it).
                assert!(
                    a.to_bits() == b.to_bits() || (*a == 0.0 && *b == 0.0),
                    "{what} {i}[{k}]: cpu {a:e} ({:#x}) gpu {b:e} ({:#x}) (lavapipe: bit for bit)",
                    a.to_bits(),
                    b.to_bits()
                );
            } else {
                assert!((a - b).abs() <= tol, "{what} {i}[{k}]: cpu {a:e} gpu {b:e}");
            }
        }
    }
    fn vec4s(&self, what: &str, cpu: &[Vec4], gpu: &[Vec4]) {
        assert_eq!(cpu.len(), gpu.len(), "{what}: lengths");
        for (i, (a, b)) in cpu.iter().zip(gpu).enumerate() {
            self.floats(what, i, a, b, 1e-5 * self.scale);
        }
    }
    fn points(&self, what: &str, cpu: &[SurfacePoint], gpu: &[SurfacePoint]) -> usize {
        assert_eq!(cpu.len(), gpu.len(), "{what}: lengths");
        let mut hits = 0;
        for (i, (a, b)) in cpu.iter().zip(gpu).enumerate() {
            assert_eq!(a.hit, b.hit, "{what} {i}: hit cpu {a:?} gpu {b:?}");
            assert_eq!(a.face, b.face, "{what} {i}: face cpu {a:?} gpu {b:?}");
            self.floats(what, i, &a.pos, &b.pos, 1e-5 * self.scale);
            self.floats(what, i, &a.uv, &b.uv, 1e-5);
            self.floats(what, i, &[a.t], &[b.t], 1e-5 * self.scale.max(1.0));
            hits += a.hit as usize;
        }
        hits
    }
}

fn load(name: &str) -> Option<TriMesh> {
    let dir = common::meshes_dir()?;
    let l = io::read_mesh(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    Some(validate::validate(l.mesh).unwrap().0)
}

/// A relaxation input: a level's connectivity with perturbed positions and pre-images.
struct RelaxCase {
    topo: Topology,
    fan: Vec<[u32; 2]>,
    surface: Vec<Vec4>,
    sphere: Vec<Vec4>,
    density: Vec<f32>,
    normals: Vec<Vec4>,
}

impl RelaxCase {
    fn new(m: &TriMesh, sphere_pts: &[DVec3], seed: u64) -> Self {
        let topo = Topology::new(m.positions.len(), &m.faces);
        let fan = topo.fan(&m.faces);
        let mut rng = Rng(seed);
        let scale = m.diagonal() * 1e-3;
        let surface: Vec<Vec4> = m
            .positions
            .iter()
            .map(|&p| to4(p + scale * rng.unit()))
            .collect();
        let sphere: Vec<Vec4> = sphere_pts
            .iter()
            .map(|&p| to4((p + 0.01 * rng.unit()).normalize()))
            .collect();
        let mut density = Vec::new();
        kernels::density(&topo.ring_offsets, &topo.ring, &surface, &mut density);
        let normals = m.vertex_normals().iter().map(|&n| to4(n)).collect();
        Self {
            topo,
            fan,
            surface,
            sphere,
            density,
            normals,
        }
    }

    fn compare(&self, g: &GpuKernels, what: &str, metric: &Metric) {
        let n = self.surface.len();
        // density
        let (mut dc, mut dg) = (Vec::new(), Vec::new());
        kernels::density(
            &self.topo.ring_offsets,
            &self.topo.ring,
            &self.surface,
            &mut dc,
        );
        g.density(
            &self.topo.ring_offsets,
            &self.topo.ring,
            &self.surface,
            &mut dg,
        );
        assert_eq!(dc.len(), n);
        for (i, (a, b)) in dc.iter().zip(&dg).enumerate() {
            metric.floats(&format!("{what} density"), i, &[*a], &[*b], 1e-5 * a.abs());
        }
        // relax, both variants the pipeline uses (MODE_SPHERE reads no normals)
        for (mode, shape, normals) in [
            (MODE_SPHERE, 0.0, &[][..]),
            (MODE_SURFACE, 0.0, &self.normals[..]),
            (MODE_SURFACE, 0.3, &self.normals[..]),
        ] {
            let params = RelaxParams {
                vertex_count: n as u32,
                mode,
                alpha: 0.37,
                shape,
            };
            let (mut c, mut o) = (Vec::new(), Vec::new());
            let args = (
                &self.topo.ring_offsets[..],
                &self.topo.ring[..],
                &self.fan[..],
            );
            kernels::relax(
                &params,
                args.0,
                args.1,
                args.2,
                &self.surface,
                &self.sphere,
                &self.density,
                normals,
                &mut c,
            );
            g.relax(
                &params,
                args.0,
                args.1,
                args.2,
                &self.surface,
                &self.sphere,
                &self.density,
                normals,
                &mut o,
            );
            metric.vec4s(&format!("{what} relax mode {mode} shape {shape}"), &c, &o);
            // Ping-pong: five Jacobi steps on the GPU against five CPU steps fed back.
            let steps = 5;
            let mut s = self.surface.clone();
            let mut p = self.sphere.clone();
            for _ in 0..steps {
                kernels::relax(
                    &params,
                    args.0,
                    args.1,
                    args.2,
                    &s,
                    &p,
                    &self.density,
                    normals,
                    &mut c,
                );
                if mode == MODE_SURFACE {
                    s = c.clone();
                } else {
                    p = c.clone();
                }
            }
            let o = g
                .relax_iterate(
                    &params,
                    args.0,
                    args.1,
                    args.2,
                    &self.surface,
                    &self.sphere,
                    &self.density,
                    normals,
                    steps,
                )
                .expect("fits the device");
            metric.vec4s(&format!("{what} relax x{steps} mode {mode}"), &c, &o);
        }
    }
}

#[test]
fn relax_cpu_matches_gpu() {
    let Some(g) = gpu() else { return };
    // Random: a perturbed icosphere.
    let m = shapes::icosphere(4);
    let case = RelaxCase::new(&m, &m.positions, 3);
    case.compare(&g, "icosphere", &Metric::new(&g, 1.0));
    // Real: spot.obj with its own sphere map.
    if let Some(m) = load("spot.obj") {
        let map = sphere::parameterize(&m).unwrap();
        let case = RelaxCase::new(&m, &map.points, 5);
        case.compare(&g, "spot", &Metric::new(&g, m.diagonal() as f32));
    }
}

/// M' = the sphere map of `m`, and random queries on the sphere.
fn sphere_eval_case(
    m: &TriMesh,
    sphere_pts: &[DVec3],
    n: usize,
    seed: u64,
) -> (Surfaces, Vec<Vec4>) {
    let surfaces = Surfaces::new(m, sphere_pts);
    let mut rng = Rng(seed);
    let mut q: Vec<Vec4> = (0..n).map(|_| to4(rng.unit())).collect();
    // And exactly the vertices of M' (ties between faces on edges and corners).
    q.extend(sphere_pts.iter().take(n / 4).map(|&p| to4(p)));
    // And all of them again with a hint (`sphere_eval::hinted`): the face the CPU found for
    // every other one, a wrong face for the rest.
    let found = kernels::sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface);
    let faces = m.faces.len() as u32;
    let hinted: Vec<Vec4> = q
        .iter()
        .zip(&found)
        .enumerate()
        .map(|(i, (p, r))| {
            let face = if i % 2 == 0 {
                r.face
            } else {
                (r.face + i as u32) % faces
            };
            kernels::sphere_eval::hinted(glam::Vec3::new(p[0], p[1], p[2]), face)
        })
        .collect();
    q.extend(hinted);
    (surfaces, q)
}

#[test]
fn sphere_eval_cpu_matches_gpu() {
    let Some(g) = gpu() else { return };
    let m = shapes::ellipsoid(DVec3::new(2.0, 1.0, 0.5), 4);
    let s = shapes::icosphere(4);
    let (surfaces, q) = sphere_eval_case(&m, &s.positions, 20_000, 7);
    let metric = Metric::new(&g, 2.0);
    let cpu = kernels::sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface);
    let out = g.sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface);
    let hits = metric.points("ellipsoid sphere_eval", &cpu, &out);
    assert_eq!(hits, q.len(), "every query on the sphere finds a face");
    if let Some(m) = load("spot.obj") {
        let map = sphere::parameterize(&m).unwrap();
        let (surfaces, q) = sphere_eval_case(&m, &map.points, 50_000, 9);
        let metric = Metric::new(&g, m.diagonal() as f32);
        let cpu = kernels::sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface);
        let out = g.sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface);
        let hits = metric.points("spot sphere_eval", &cpu, &out);
        assert_eq!(hits, q.len());
    }
}

/// Rays from near each vertex along its normal (with random offsets and limits), and rays
/// in random directions from random points in the bounding box (many miss).
fn project_rays(m: &TriMesh, seed: u64) -> Vec<ProjectRay> {
    let mut rng = Rng(seed);
    let d = m.diagonal();
    let normals = m.vertex_normals();
    let (lo, hi) = m.bounds();
    let mut rays: Vec<ProjectRay> = (0..m.positions.len())
        .map(|v| {
            let o = m.positions[v] + normals[v] * (rng.next() - 0.5) * 0.02 * d;
            ProjectRay {
                origin: [o.x as f32, o.y as f32, o.z as f32, (0.05 * d) as f32],
                dir: to4(normals[v]),
            }
        })
        .collect();
    // Rays through points just outside or inside an edge of a face, at the edge slack
    // (u + v = 1 + k·EDGE_EPS, k near 1): where a compiler's re-association would show.
    for f in 0..m.faces.len().min(20_000) {
        let [a, b, c] = m.corners(f);
        let n = (b - a).cross(c - a).normalize();
        let k = 1.0 + 1e-5 * (0.8 + 0.4 * rng.next());
        let u = rng.next() * k;
        let p = a * (1.0 - k) + b * u + c * (k - u);
        let o = p - n * 1e-3 * d;
        rays.push(ProjectRay {
            origin: [o.x as f32, o.y as f32, o.z as f32, (2e-3 * d) as f32],
            dir: to4(n),
        });
    }
    for _ in 0..m.positions.len() {
        let o = lo + (hi - lo) * DVec3::new(rng.next(), rng.next(), rng.next());
        rays.push(ProjectRay {
            origin: [o.x as f32, o.y as f32, o.z as f32, (rng.next() * d) as f32],
            dir: to4(rng.unit()),
        });
    }
    rays
}

#[test]
fn project_cpu_matches_gpu() {
    let Some(g) = gpu() else { return };
    let m = shapes::ellipsoid(DVec3::new(2.0, 1.0, 0.7), 5);
    let bvh = MeshBvh::new(m.positions.iter().map(|&p| to4(p)).collect(), &m.faces);
    let rays = project_rays(&m, 11);
    let metric = Metric::new(&g, m.diagonal() as f32);
    let hits = metric.points(
        "ellipsoid project",
        &kernels::project(&rays, &bvh),
        &g.project(&rays, &bvh),
    );
    assert!(
        hits > rays.len() / 2,
        "only {hits} of {} rays hit",
        rays.len()
    );
    if let Some(m) = load("armadillo.obj") {
        let bvh = MeshBvh::new(m.positions.iter().map(|&p| to4(p)).collect(), &m.faces);
        let rays = project_rays(&m, 13);
        let metric = Metric::new(&g, m.diagonal() as f32);
        let hits = metric.points(
            "armadillo project",
            &kernels::project(&rays, &bvh),
            &g.project(&rays, &bvh),
        );
        assert!(
            hits > rays.len() / 2,
            "only {hits} of {} rays hit",
            rays.len()
        );
    }
}

/// A tiny window limit splits every per-invocation array into many dispatches; the results
/// do not change.
#[test]
fn split_dispatches_match_the_cpu() {
    let Some(g) = gpu() else { return };
    let g = g.with_window_limit(8 << 10);
    let m = shapes::ellipsoid(DVec3::new(2.0, 1.0, 0.5), 4);
    let s = shapes::icosphere(4);
    let metric = Metric::new(&g, 2.0);
    let case = RelaxCase::new(&m, &s.positions, 17);
    case.compare(&g, "split", &metric);
    let (surfaces, q) = sphere_eval_case(&m, &s.positions, 5_000, 19);
    metric.points(
        "split sphere_eval",
        &kernels::sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface),
        &g.sphere_eval(&q, &surfaces.sphere_bvh, &surfaces.surface),
    );
    let rays = project_rays(&m, 23);
    metric.points(
        "split project",
        &kernels::project(&rays, &surfaces.surface_bvh),
        &g.project(&rays, &surfaces.surface_bvh),
    );
    let job = g
        .project_job(&rays, &surfaces.surface_bvh)
        .unwrap()
        .unwrap();
    assert!(
        job.dispatches.len() >= rays.len() * 32 / (8 << 10),
        "{} dispatches for {} rays",
        job.dispatches.len(),
        rays.len()
    );
    assert_eq!(g.cpu_fallbacks(), 0);
}

/// The chunk planner (no device): chunks tile 0..n in order, start on granules, and every
/// window fits the limit.
#[test]
fn chunk_plan_tiles_and_fits() {
    let m = shapes::icosphere(5);
    let topo = Topology::new(m.positions.len(), &m.faces);
    let n = m.positions.len();
    for limit in [4096u64, 10_000, 1 << 20] {
        let plan = plan_chunks(
            n,
            &[4, 16],
            Some((&topo.ring_offsets, &[4, 8])),
            limit,
            1 << 20,
        )
        .unwrap();
        let mut next = 0;
        for c in &plan {
            assert_eq!(c.first, next);
            assert_eq!(c.first % gpu::GRANULE, 0);
            assert!(c.count > 0);
            assert!((c.count as u64 + 1) * 16 <= limit);
            assert!(c.slot_base <= topo.ring_offsets[c.first as usize]);
            assert_eq!(c.slot_base % 64, 0);
            assert_eq!(c.slot_end, topo.ring_offsets[(c.first + c.count) as usize]);
            assert!((c.slot_end - c.slot_base + 1) as u64 * 8 <= limit);
            next += c.count;
        }
        assert_eq!(next as usize, n);
        if limit == 1 << 20 {
            assert_eq!(plan.len(), 1, "everything fits one window");
        } else {
            assert!(plan.len() > 1);
        }
    }
    // The dispatch size limit splits too; and a limit below one granule cannot be planned.
    assert_eq!(
        plan_chunks(1000, &[4], None, 1 << 20, 128).unwrap().len(),
        8
    );
    assert!(plan_chunks(1000, &[32], None, 256, 1 << 20).is_none());
}

/// A whole remesh with `--backend gpu` gives the same hierarchy as the CPU: connectivity
/// identical, positions within 1e-6 of the diagonal (spot.obj to level 4, armadillo.obj to
/// level 3, to keep CI short).
#[test]
fn remesh_gpu_matches_cpu_on_real_meshes() {
    let Some(g) = gpu() else { return };
    let Some(_) = common::meshes_dir() else {
        return;
    };
    for (name, levels) in [("spot.obj", 4), ("armadillo.obj", 3)] {
        let m = load(name).unwrap();
        let mut opts = Options::default();
        opts.wrap.levels = levels;
        opts.skip_metrics = true;
        let cpu = shrinkwrap::remesh(m.clone(), &opts, &CpuKernels, &|_, _, _| {}).unwrap();
        let out = shrinkwrap::remesh(m.clone(), &opts, &g, &|_, _, _| {}).unwrap();
        let diag = m.diagonal();
        let mut worst = 0.0f64;
        assert_eq!(cpu.hierarchy.levels.len(), out.hierarchy.levels.len());
        for (k, (a, b)) in cpu
            .hierarchy
            .levels
            .iter()
            .zip(&out.hierarchy.levels)
            .enumerate()
        {
            assert_eq!(a.faces, b.faces, "{name}: connectivity of level {k}");
            assert_eq!(a.positions.len(), b.positions.len());
            for (p, q) in a.positions.iter().zip(&b.positions) {
                worst = worst.max((*p - *q).length() / diag);
            }
        }
        eprintln!(
            "{name} level {levels}: largest CPU/GPU position difference {worst:e} of the diagonal; {}",
            out.summary.backend
        );
        assert!(worst <= 1e-6, "{name}: positions differ by {worst:e}");
        assert_eq!(g.cpu_fallbacks(), 0);
        for (a, b) in cpu.summary.per_level.iter().zip(&out.summary.per_level) {
            assert_eq!(a.domain, b.domain, "{name}: domain of level {}", a.level);
        }
    }
}

#[test]
fn backend_selection() {
    let s = gpu::select(Backend::Cpu).unwrap();
    assert_eq!(s.kind, "cpu");
    assert!(s.message.contains("cpu"));
    assert!("bogus".parse::<Backend>().is_err());
    // auto: a hardware GPU, or the CPU with the reason.
    let s = gpu::select(Backend::Auto).unwrap();
    match s.kind {
        "gpu" => assert!(!s.adapter.unwrap().contains(", Cpu")),
        _ => assert!(
            s.message.contains("no hardware GPU adapter"),
            "{}",
            s.message
        ),
    }
}

/// `--backend` on the command line: the report names the backend and the adapter; a wrong
/// value is refused with the choices.
#[test]
fn cli_backend_option_reaches_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_shrinkwrap");
    let mut kinds = vec!["cpu"];
    if gpu().is_some() {
        kinds.push("gpu");
    }
    for kind in kinds {
        let out = dir.path().join(kind);
        let run = std::process::Command::new(exe)
            .args(["demo", "--levels", "1", "--backend", kind, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{kind}: {stderr}");
        assert!(stderr.contains(&format!("backend: {kind}")), "{stderr}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(report["backend"]["kind"], kind);
        assert_eq!(report["backend"]["adapter"].is_string(), kind == "gpu");
        assert!(
            report["summary"]["backend"]
                .as_str()
                .unwrap()
                .starts_with(kind)
        );
    }
    let run = std::process::Command::new(exe)
        .args(["demo", "--backend", "quantum", "--out"])
        .arg(dir.path().join("x"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("cpu") && stderr.contains("gpu") && stderr.contains("auto"),
        "{stderr}"
    );
}
