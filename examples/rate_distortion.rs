//! Rate-distortion study of the progressive stream (paper Sect. 8.1), against meshoptimizer.
//!
//! For each mesh: remesh to level 5, encode the hierarchy with Loop and with Butterfly
//! prediction (the defaults: 12 bits, 9 for tangential components, 256-byte packets), decode the first 0, 1, 3, 10, 30 and 100% of the
//! packets, and measure bytes received and the two-sided Hausdorff and RMS distance to the
//! ORIGINAL input (relative to its bounding-box diagonal, `metrics::surface_distances`).
//! Beside them, the original mesh simplified with meshoptimizer (`meshopt::simplify`, no
//! error limit) to the largest triangle count whose encoding fits each byte budget: positions
//! quantized on the same 12-bit grid (u16 × 4 per vertex), vertex cache and fetch optimised,
//! then meshoptimizer's own index and vertex buffer codecs, plus 24 bytes for the grid's origin
//! and scale and the two counts.
//!
//! ```sh
//! cargo run --release --features rate-distortion --example rate_distortion -- \
//!     [--meshes DIR] [--out docs] [MESH …]
//! ```
//! writes `OUT/rate_distortion.png` and `OUT/rate_distortion_tables.md` (OUT defaults to docs/).

use anyhow::{Context, Result, anyhow, bail};
use glam::DVec3;
use plotters::prelude::*;
use shrinkwrap::kernels::CpuKernels;
use shrinkwrap::metrics::{Distances, surface_distances};
use shrinkwrap::progressive::{
    DecodeOptions, EncodeOptions, Hierarchy, Predictor, decode_bytes, encode,
};
use shrinkwrap::{Options, TriMesh};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

const FRACTIONS: [f64; 6] = [0.0, 0.01, 0.03, 0.1, 0.3, 1.0];
const LEVELS: u32 = 5;
const BITS: u32 = 12;

struct Point {
    bytes: usize,
    coefficients: usize,
    d: Distances,
}

struct Simplified {
    budget: usize,
    bytes: usize,
    triangles: usize,
    d: Distances,
}

struct Study {
    name: String,
    input_faces: usize,
    finest_vertices: usize,
    base_faces: usize,
    remesh: Distances,
    runs: Vec<(Predictor, usize, Vec<Point>)>,
    meshopt: Vec<Simplified>,
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let mut dir = std::env::var_os("SHRINKWRAP_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes"));
    let mut out = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs");
    let mut names = vec![];
    while let Some(a) = args.next() {
        match a.as_str() {
            "--meshes" => dir = args.next().context("--meshes DIR")?.into(),
            "--out" => out = args.next().context("--out DIR")?.into(),
            _ => names.push(a),
        }
    }
    if names.is_empty() {
        names = ["spot.obj", "fandisk.off", "armadillo.obj", "igea.ply"]
            .map(String::from)
            .to_vec();
    }
    std::fs::create_dir_all(&out)?;
    let mut studies = vec![];
    for name in &names {
        let t = Instant::now();
        let s = study(&dir.join(name), name)?;
        eprintln!("{name}: {:.1} s", t.elapsed().as_secs_f64());
        studies.push(s);
    }
    let md = table(&studies);
    std::fs::write(out.join("rate_distortion_tables.md"), &md)?;
    print!("{md}");
    plot(&studies, &out.join("rate_distortion.png"))?;
    eprintln!(
        "wrote {0}/rate_distortion_tables.md, {0}/rate_distortion.png",
        out.display()
    );
    Ok(())
}

fn study(path: &std::path::Path, name: &str) -> Result<Study> {
    let loaded = shrinkwrap::mesh::io::read_mesh(path)?;
    let mut opts = Options::default();
    opts.wrap.levels = LEVELS;
    opts.skip_metrics = true;
    let r = shrinkwrap::remesh(loaded.mesh, &opts, &CpuKernels, &|_, _, _| {})?;
    let input = r.input.clone();
    let remesh = surface_distances(&input, r.finest());
    let h = Hierarchy::from_levels(&r.hierarchy.levels)?;
    let mut runs = vec![];
    for predictor in [Predictor::Loop, Predictor::Butterfly] {
        let e = encode(
            &h,
            &EncodeOptions {
                predictor,
                bits: BITS,
                ..Default::default()
            },
        )?;
        let mut points = vec![];
        for fraction in FRACTIONS {
            let (mesh, rep) = decode_bytes(
                &e.bytes,
                &DecodeOptions {
                    fraction,
                    ..Default::default()
                },
            )?;
            let packets = rep.packets_used;
            points.push(Point {
                bytes: e.header_bytes + packets * 256,
                coefficients: e.per_packet[..packets].iter().sum(),
                d: surface_distances(&input, &mesh),
            });
        }
        runs.push((predictor, e.coefficients, points));
    }
    let mut budgets: Vec<usize> = runs
        .iter()
        .flat_map(|r| r.2.iter().map(|p| p.bytes))
        .collect();
    budgets.sort_unstable();
    budgets.dedup();
    let meshopt = budgets
        .into_iter()
        .filter_map(|b| simplify_to_budget(&input, b))
        .collect();
    Ok(Study {
        name: name.to_string(),
        input_faces: input.faces.len(),
        finest_vertices: r.finest().positions.len(),
        base_faces: r.hierarchy.levels[0].faces.len(),
        remesh,
        runs,
        meshopt,
    })
}

/// meshoptimizer's encoding of `input` simplified to `target` indices: (bytes, mesh).
fn meshopt_encoded(input: &TriMesh, target: usize) -> (usize, TriMesh) {
    let pos: Vec<[f32; 3]> = input
        .positions
        .iter()
        .map(|p| p.as_vec3().to_array())
        .collect();
    let idx: Vec<u32> = input.faces.iter().flatten().copied().collect();
    let adapter =
        meshopt::VertexDataAdapter::new(bytemuck::cast_slice(&pos), 12, 0).expect("adapter");
    let simplified = meshopt::simplify(
        &idx,
        &adapter,
        target,
        1.0,
        meshopt::SimplifyOptions::None,
        None,
    );
    let (lo, hi) = input.bounds();
    let step = (hi - lo).max_element() / (1u64 << BITS) as f64;
    let grid: Vec<[u16; 4]> = input
        .positions
        .iter()
        .map(|&p| {
            let g = ((p - lo) / step).round();
            [g.x as u16, g.y as u16, g.z as u16, 0]
        })
        .collect();
    let mut indices = meshopt::optimize_vertex_cache(&simplified, grid.len());
    let verts = meshopt::optimize_vertex_fetch(&mut indices, &grid);
    let ib = meshopt::encode_index_buffer(&indices, verts.len()).expect("index codec");
    let vb = meshopt::encode_vertex_buffer(&verts).expect("vertex codec");
    let mesh = TriMesh::new(
        verts
            .iter()
            .map(|g| lo + step * DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64))
            .collect(),
        indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect(),
    );
    (ib.len() + vb.len() + 24, mesh)
}

/// The largest simplification whose encoding fits `budget` bytes (bisection on the target).
fn simplify_to_budget(input: &TriMesh, budget: usize) -> Option<Simplified> {
    let (mut lo, mut hi) = (1usize, input.faces.len());
    let mut best: Option<(usize, TriMesh)> = None;
    while lo <= hi {
        let mid = (lo + hi) / 2;
        let (bytes, mesh) = meshopt_encoded(input, 3 * mid);
        if bytes <= budget && !mesh.faces.is_empty() {
            best = Some((bytes, mesh));
            lo = mid + 1;
        } else {
            hi = mid - 1;
        }
    }
    let (bytes, mesh) = best?;
    Some(Simplified {
        budget,
        bytes,
        triangles: mesh.faces.len(),
        d: surface_distances(input, &mesh),
    })
}

fn table(studies: &[Study]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "<!-- written by `cargo run --release --features rate-distortion --example rate_distortion` -->\n"
    );
    for st in studies {
        let _ = writeln!(
            s,
            "### {} ({} faces in; S{LEVELS}: {} base faces, {} vertices; S{LEVELS} itself: Hausdorff {:.3}%, RMS {:.4}%)\n",
            st.name,
            st.input_faces,
            st.base_faces,
            st.finest_vertices,
            st.remesh.hausdorff * 100.0,
            st.remesh.rms * 100.0
        );
        let _ = writeln!(
            s,
            "| fraction | Loop bytes | coeffs | Hausdorff | RMS | meshopt at that budget: bytes, triangles, Hausdorff, RMS | Butterfly bytes | coeffs | Hausdorff | RMS | meshopt at that budget: bytes, triangles, Hausdorff, RMS |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        for i in 0..FRACTIONS.len() {
            let _ = write!(s, "| {:.0}% ", FRACTIONS[i] * 100.0);
            for (_, total, points) in &st.runs {
                let p = &points[i];
                let _ = write!(
                    s,
                    "| {} | {} ({:.1}%) | {:.3}% | {:.4}% ",
                    p.bytes,
                    p.coefficients,
                    100.0 * p.coefficients as f64 / (*total).max(1) as f64,
                    p.d.hausdorff * 100.0,
                    p.d.rms * 100.0
                );
                match st.meshopt.iter().find(|m| m.budget == p.bytes) {
                    Some(m) => {
                        let _ = write!(
                            s,
                            "| {} B, {} tri, {:.3}%, {:.4}% ",
                            m.bytes,
                            m.triangles,
                            m.d.hausdorff * 100.0,
                            m.d.rms * 100.0
                        );
                    }
                    None => {
                        let _ = write!(s, "| nothing fits ");
                    }
                }
            }
            let _ = writeln!(s, "|");
        }
        let _ = writeln!(s);
    }
    s
}

fn plot(studies: &[Study], path: &std::path::Path) -> Result<()> {
    let font = [
        "DejaVuSans.ttf",
        "dejavu/DejaVuSans.ttf",
        "truetype/dejavu/DejaVuSans.ttf",
    ]
    .iter()
    .map(|f| PathBuf::from("/usr/share/fonts").join(f))
    .chain([PathBuf::from(
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    )])
    .find(|p| p.is_file());
    let Some(font) = font else {
        bail!("no DejaVuSans.ttf under /usr/share/fonts (apt-get install fonts-dejavu-core)");
    };
    let bytes: &'static [u8] = Box::leak(std::fs::read(&font)?.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow!("cannot load {}", font.display()))?;
    let e = |x: &dyn std::fmt::Debug| anyhow!("plot: {x:?}");
    let rows = studies.len() as u32;
    let root = BitMapBackend::new(path, (1400, 420 * rows)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let areas = root.split_evenly((rows as usize, 2));
    let colours = [
        RGBColor(200, 60, 40),
        RGBColor(40, 90, 200),
        RGBColor(30, 140, 60),
    ];
    for (i, st) in studies.iter().enumerate() {
        for (j, (what, get)) in [
            (
                "Hausdorff",
                (|d: &Distances| d.hausdorff) as fn(&Distances) -> f64,
            ),
            ("RMS", |d: &Distances| d.rms),
        ]
        .into_iter()
        .enumerate()
        {
            let mut series: Vec<(String, Vec<(f64, f64)>)> = st
                .runs
                .iter()
                .map(|(p, _, pts)| {
                    (
                        format!("{} (S{LEVELS} stream)", p.name()),
                        pts.iter()
                            .map(|q| (q.bytes as f64, 100.0 * get(&q.d)))
                            .collect(),
                    )
                })
                .collect();
            series.push((
                "meshoptimizer (simplified input)".into(),
                st.meshopt
                    .iter()
                    .map(|m| (m.bytes as f64, 100.0 * get(&m.d)))
                    .collect(),
            ));
            let all = series.iter().flat_map(|s| s.1.iter());
            let (x0, x1) = all
                .clone()
                .fold((f64::MAX, 0.0f64), |a, p| (a.0.min(p.0), a.1.max(p.0)));
            let (y0, y1) = all.fold((f64::MAX, 0.0f64), |a, p| (a.0.min(p.1), a.1.max(p.1)));
            let mut chart = ChartBuilder::on(&areas[2 * i + j])
                .caption(
                    format!("{}: {what} to the input", st.name),
                    ("sans-serif", 22),
                )
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(
                    (x0 * 0.8..x1 * 1.25).log_scale(),
                    (y0 * 0.8..y1 * 1.25).log_scale(),
                )
                .map_err(|x| e(&x))?;
            chart
                .configure_mesh()
                .x_desc("bytes received")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_desc(format!("{what}, % of diagonal"))
                .label_style(("sans-serif", 15))
                .draw()
                .map_err(|x| e(&x))?;
            for (k, (label, pts)) in series.into_iter().enumerate() {
                let c = colours[k];
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(|x| e(&x))?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled())))
                    .map_err(|x| e(&x))?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font(("sans-serif", 15))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(|x| e(&x))?;
        }
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
