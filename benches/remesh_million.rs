//! End to end: igea.ply subdivided once (1-to-4 midpoint split, 1.07M faces) remeshed to
//! level 7, on each backend named in SHRINKWRAP_BACKENDS (default "cpu,gpu"). One timed run
//! per backend (criterion's 10 samples would take far too long here), wall clock per stage,
//! and the seconds spent inside the kernel calls (the rest is the pipeline's CPU-side work).
//! SHRINKWRAP_LEVELS overrides the level, SHRINKWRAP_INPUT=spot.obj etc. the input (used as
//! is, not subdivided).
//! Run: `cargo bench --bench remesh_million` (figures in BENCHMARKS.md).

use shrinkwrap::gpu::{self, Backend};
use shrinkwrap::kernels::{Kernels, MeshBvh, ProjectRay, RelaxParams, SurfacePoint, Vec4};
use shrinkwrap::{Options, TriMesh, mesh};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

/// Seconds spent inside each kernel call, to see what the rest of the pipeline costs.
struct Timed<'a> {
    inner: &'a dyn Kernels,
    seconds: Mutex<[f64; 4]>,
}

impl Timed<'_> {
    fn time<T>(&self, k: usize, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let r = f();
        self.seconds.lock().unwrap()[k] += t.elapsed().as_secs_f64();
        r
    }
}

impl Kernels for Timed<'_> {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn relax(
        &self,
        p: &RelaxParams,
        o: &[u32],
        r: &[u32],
        f: &[[u32; 2]],
        s: &[Vec4],
        q: &[Vec4],
        d: &[f32],
        n: &[Vec4],
        out: &mut Vec<Vec4>,
    ) {
        self.time(0, || self.inner.relax(p, o, r, f, s, q, d, n, out))
    }
    fn density(&self, o: &[u32], r: &[u32], s: &[Vec4], out: &mut Vec<f32>) {
        self.time(1, || self.inner.density(o, r, s, out))
    }
    fn sphere_eval(&self, q: &[Vec4], b: &MeshBvh, s: &[Vec4]) -> Vec<SurfacePoint> {
        self.time(2, || self.inner.sphere_eval(q, b, s))
    }
    fn project(&self, r: &[ProjectRay], b: &MeshBvh) -> Vec<SurfacePoint> {
        self.time(3, || self.inner.project(r, b))
    }
}

fn subdivide_once(m: &TriMesh) -> TriMesh {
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
    TriMesh::new(pos, faces)
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` passes nothing: run only when benched.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let dir = std::env::var_os("SHRINKWRAP_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes"));
    let custom = std::env::var("SHRINKWRAP_INPUT").ok();
    let name = custom.clone().unwrap_or_else(|| "igea.ply".into());
    let Ok(loaded) = mesh::io::read_mesh(&dir.join(&name)) else {
        eprintln!("skipping: {name} not found in {}", dir.display());
        return;
    };
    let input = if custom.is_some() {
        loaded.mesh
    } else {
        subdivide_once(&loaded.mesh)
    };
    let levels: u32 = std::env::var("SHRINKWRAP_LEVELS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7);
    let backends = std::env::var("SHRINKWRAP_BACKENDS").unwrap_or_else(|_| "cpu,gpu".into());
    for name in backends.split(',') {
        let backend: Backend = name.parse().expect("cpu, gpu or auto");
        let t = Instant::now();
        let selected = match gpu::select(backend) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{name}: {e}");
                continue;
            }
        };
        let setup = t.elapsed().as_secs_f64();
        let mut opts = Options::default();
        opts.wrap.levels = levels;
        // The paper's grown base, as when the figures in BENCHMARKS.md were taken (the base
        // choice would add probe runs and may pick a larger base).
        opts.base.strategy = shrinkwrap::base::BaseStrategy::Grow;
        let timed = Timed {
            inner: &*selected.kernels,
            seconds: Mutex::new([0.0; 4]),
        };
        let t = Instant::now();
        let r = shrinkwrap::remesh(input.clone(), &opts, &timed, &|_, _, _| {})
            .expect("remesh succeeds");
        let total = t.elapsed().as_secs_f64();
        let s = &r.summary.seconds;
        let k = *timed.seconds.lock().unwrap();
        println!(
            "remesh_million {name}: {} faces -> level {levels}: {} faces in {total:.2} s (+ {setup:.2} s device setup) [validate {:.2}, sphere {:.2}, base {:.2}, shrink wrap {:.2}, metrics {:.2}; inside kernel calls: relax {:.2}, density {:.2}, sphere_eval {:.2}, project {:.2}] on {}",
            r.summary.input_faces,
            r.summary.output_faces,
            s.validate,
            s.parameterize,
            s.base_mesh,
            s.shrink_wrap,
            s.metrics,
            k[0],
            k[1],
            k[2],
            k[3],
            r.summary.backend
        );
    }
}
