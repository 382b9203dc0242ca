//! The `shrinkwrap` command line: `remesh` a mesh file, run the built-in `demo`, `render` a
//! picture, `batch`-convert a whole folder, or `encode` and `decode` a progressive stream of a
//! hierarchy.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use shrinkwrap::base::BaseStrategy;
use shrinkwrap::error::counted;
use shrinkwrap::gpu::{self, Backend};
use shrinkwrap::mesh::io;
use shrinkwrap::progressive;
use shrinkwrap::remesh::FinishedRole;
use shrinkwrap::{Options, Remeshed, TriMesh};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

#[derive(Parser)]
#[command(
    name = "shrinkwrap",
    version,
    about = "Remesh closed genus-0 triangle meshes into meshes with subdivision connectivity (Kobbelt et al. 1999, shrink wrapping)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Remesh INPUT (.obj .ply .off .stl) and write the finest level S_m.
    Remesh {
        input: PathBuf,
        /// Output mesh (.obj or .ply) for the finest level.
        #[arg(short, long)]
        output: PathBuf,
        /// Also write DIR/level_0.obj … DIR/level_M.obj and DIR/param.txt.
        #[arg(long, value_name = "DIR")]
        hierarchy: Option<PathBuf>,
        /// On failure, write {"kind", "message"} to this JSON file (for drivers such as batch).
        #[arg(long, value_name = "FILE.json")]
        error_report: Option<PathBuf>,
        #[command(flatten)]
        common: Common,
    },
    /// Remesh every mesh file under IN_DIR (recursively) into OUT_DIR, one child process and
    /// one output folder per mesh, with OUT_DIR/summary.csv; reruns skip finished meshes.
    Batch {
        in_dir: PathBuf,
        out_dir: PathBuf,
        /// Subdivision levels m of every mesh.
        #[arg(short, long, default_value_t = 5)]
        levels: u32,
        /// Target face count of each base mesh (default: chosen per mesh).
        #[arg(long, value_name = "N")]
        base_faces: Option<usize>,
        /// How each base mesh is built (as `remesh --base`).
        #[arg(long, value_enum, default_value_t = BaseArg::Auto)]
        base: BaseArg,
        /// Meshes converted at once [default: number of CPU cores].
        #[arg(short, long, value_name = "N")]
        jobs: Option<usize>,
        /// Only the files whose path hashes to K of N (K counts from 0); the summary is then
        /// summary-K-of-N.csv.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Kill a mesh's conversion after this many seconds (status `timeout`).
        #[arg(long, value_name = "SECS")]
        timeout_per_mesh: Option<f64>,
        /// Pass `--canonical-order` on: each output does not depend on the order of the
        /// vertices and faces in its input file.
        #[arg(long)]
        canonical_order: bool,
        /// Pass `--no-snap` on: no mesh has its finest level snapped onto corners and tips.
        #[arg(long)]
        no_snap: bool,
        /// Pass `--no-second-opinion` on: each mesh's result is its chosen base's, whatever
        /// it misses (a conversion's time is then more predictable).
        #[arg(long)]
        no_second_opinion: bool,
        /// Memory the meshes converted at once may use together, in GiB [default: what the
        /// system has available]; each gets an equal share as its `--memory-limit`.
        #[arg(long, value_name = "GIB")]
        memory_limit: Option<f64>,
        /// No progress bar and no closing line.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Draw a mesh file, or a hierarchy folder coloured by base patch, into a PNG (offscreen,
    /// through wgpu; any Vulkan driver, Mesa's lavapipe included).
    Render {
        /// A mesh file, or a folder with level_0.obj … (a `remesh --hierarchy` folder, or a
        /// `demo` or `batch` output folder).
        input: PathBuf,
        /// The PNG to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Width and height of the picture (of each panel with --sheet), in pixels.
        #[arg(long, default_value_t = 1024)]
        size: u32,
        /// Viewing direction: degrees around the up (y) axis, degrees above the horizon.
        #[arg(
            long,
            value_name = "AZIMUTH,ELEVATION",
            default_value = "30,20",
            allow_hyphen_values = true
        )]
        view: String,
        /// Input mesh, base mesh, a middle level and the finest level side by side, with
        /// captions (INPUT must be a hierarchy folder).
        #[arg(long)]
        sheet: bool,
        /// The input mesh for --sheet (default: input.obj beside the levels, or the input
        /// named by report.json).
        #[arg(long, value_name = "MESH")]
        input_mesh: Option<PathBuf>,
        /// No wireframe.
        #[arg(long)]
        no_wire: bool,
        /// Print nothing but errors.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Build a non-star-shaped test shape in code, remesh it, and write everything to DIR.
    Demo {
        #[arg(long, value_name = "DIR", default_value = "shrinkwrap-demo")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Encode a hierarchy (from `remesh --hierarchy DIR`) as a progressive, loss-tolerant stream.
    Encode {
        hierarchy: PathBuf,
        /// Output stream (format in docs/STREAM.md).
        #[arg(short, long, value_name = "FILE.swp")]
        output: PathBuf,
        #[arg(long, value_enum, default_value_t = PredictorArg::Butterfly)]
        predictor: PredictorArg,
        /// Quantization: step = largest bounding-box side / 2^bits (base, normal components).
        #[arg(long, default_value_t = 12)]
        bits: u32,
        /// Quantization of the tangential components (default: bits - 3).
        #[arg(long, value_name = "T")]
        tangent_bits: Option<u32>,
        /// Size of every packet in bytes (64 to 65535).
        #[arg(long, default_value_t = 256)]
        packet_bytes: usize,
        #[arg(short, long)]
        quiet: bool,
    },
    /// Decode a stream from whatever packets are present, in any order.
    Decode {
        input: PathBuf,
        /// Output mesh (.obj or .ply).
        #[arg(short, long)]
        output: PathBuf,
        /// Use only the most important F of the coefficients (whole packets), 0 to 1.
        #[arg(long, value_name = "F", default_value_t = 1.0)]
        fraction: f64,
        /// Simulate loss: drop each packet with probability P (with --seed).
        #[arg(long, value_name = "P")]
        drop: Option<f64>,
        /// Simulate reordering: shuffle the packets (with --seed).
        #[arg(long)]
        shuffle: bool,
        /// Seed of --drop and --shuffle.
        #[arg(long, value_name = "S", default_value_t = 0)]
        seed: u64,
        /// Reconstruct level K instead of the finest.
        #[arg(long, value_name = "K")]
        level: Option<u32>,
        #[arg(short, long)]
        quiet: bool,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum PredictorArg {
    Loop,
    Butterfly,
}

#[derive(Args)]
struct Common {
    /// Subdivision levels m: S_m has base_faces · 4^m faces.
    #[arg(short, long, default_value_t = 5)]
    levels: u32,
    /// Target face count of the base mesh S0 (even, >= 20), whichever way it is built.
    /// Default: per `--base` (grown until the cells have near equal area, at most 128 faces;
    /// sampled: 72).
    #[arg(long, value_name = "N")]
    base_faces: Option<usize>,
    /// How the base mesh is built: `grow` (the paper's: an icosahedron relaxed and split on the
    /// sphere until its cells have near equal area on M), `sample` (farthest-point samples of
    /// M joined on the sphere; 72 faces unless --base-faces), `auto` (both, each shrink-wrapped
    /// to a probe level; the one meeting more of the Hausdorff and patch-area goals, then the
    /// better-shaped, is kept unless it is farther from M).
    #[arg(long, value_enum, default_value_t = BaseArg::Auto)]
    base: BaseArg,
    /// Sweeps of shape optimisation after each sphere-domain level: better angles for a
    /// little distance on protrusions (5 sweeps at level 5: horse faces under 5° 567 → 186,
    /// Hausdorff 0.99% → 1.20%). Default 0.
    #[arg(long, value_name = "N", default_value_t = 0)]
    shape_sweeps: u32,
    /// Renumber the input's vertices and faces by their positions before any work, so that
    /// the output does not depend on their order in the file (the same shape exported by two
    /// tools gives the same result).
    #[arg(long)]
    canonical_order: bool,
    /// Do not snap the finest level onto the input's corners and tips. By default, vertices
    /// of M farther than the coverage bound from S_m get the nearest corner of S_m moved onto
    /// them where the faces around it stay well shaped (knight: Hausdorff 0.98% → 0.65%).
    #[arg(long)]
    no_snap: bool,
    /// Write the chosen base's result even when it misses a fidelity goal (Hausdorff distance
    /// over 1% of the diagonal, RMS over 0.1%, or patch-area CV over 0.35). By default the
    /// base choice's runner-up is then finished as well, and while a goal is still missed a
    /// sampled base of 128 faces, the best so far balanced, the best so far without its
    /// intrinsic flips (where it has some) and, while the Hausdorff goal is missed, the best
    /// so far with the input's long edges covered; the result meeting the most goals is
    /// written (the report's `second_opinions`).
    #[arg(long)]
    no_second_opinion: bool,
    /// Memory the run may use, in GiB [default: what the system has available]. A run whose
    /// estimate is larger is refused once the base mesh is chosen, with the levels that fit.
    #[arg(long, value_name = "GIB")]
    memory_limit: Option<f64>,
    /// Write a JSON report (counts, timings, distances, angles, flips).
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// No progress bars and no summary on stderr (errors are still printed).
    #[arg(short, long)]
    quiet: bool,
    /// Where the kernels run: `cpu` (all cores), `gpu` (a hardware GPU, else a software
    /// adapter such as lavapipe; an error if there is none), `auto` (a hardware GPU if there
    /// is one, else the CPU). The choice and the adapter are printed and go into the report.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    backend: BackendArg,
}

#[derive(Clone, Copy, ValueEnum)]
enum BaseArg {
    Grow,
    Sample,
    Auto,
}

impl From<BaseArg> for BaseStrategy {
    fn from(b: BaseArg) -> Self {
        match b {
            BaseArg::Grow => BaseStrategy::Grow,
            BaseArg::Sample => BaseStrategy::Sample,
            BaseArg::Auto => BaseStrategy::Auto,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum BackendArg {
    Cpu,
    Gpu,
    Auto,
}

impl From<BackendArg> for Backend {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Cpu => Backend::Cpu,
            BackendArg::Gpu => Backend::Gpu,
            BackendArg::Auto => Backend::Auto,
        }
    }
}

/// The backend a run used, for the report.
#[derive(serde::Serialize)]
struct BackendReport {
    kind: &'static str,
    adapter: Option<String>,
    choice: String,
}

fn main() {
    // Mesa's device-select layer prints "XDG_RUNTIME_DIR is invalid" on headless machines
    // whenever an adapter is enumerated; it selects nothing we use.
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        // SAFETY: first thing in main, before any other thread exists.
        unsafe { std::env::set_var("NODEVICE_SELECT", "1") };
    }
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {}", error_message(&e));
        std::process::exit(1);
    }
}

/// Our errors already name their cause; add a cause only where it adds something.
fn error_message(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg = format!("{msg}: {c}");
        }
    }
    msg
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Remesh {
            input,
            output,
            hierarchy,
            error_report,
            common,
        } => {
            let outcome = (|| -> Result<()> {
                check_output_ext(&output)?;
                refuse_overwrite(&input, &output)?;
                // Every output is checked before the work, not found unwritable after it.
                io::check_writable(&output)?;
                io::check_writable(&param_path(&output))?;
                if let Some(report) = &common.report {
                    io::check_writable(report)?;
                }
                if let Some(dir) = &hierarchy {
                    io::check_folder_writable(dir)?;
                }
                let loaded = io::read_mesh(&input)?;
                let notes = loaded.notes;
                let (result, backend) = run_remesh(loaded.mesh, &common, notes)?;
                write_outputs(
                    &result,
                    &backend,
                    &output,
                    hierarchy.as_deref(),
                    common.report.as_deref(),
                    &input,
                )?;
                if !common.quiet {
                    print_summary(&result, &output);
                }
                Ok(())
            })();
            if let (Err(e), Some(path)) = (&outcome, &error_report) {
                write_error_report(path, e)?;
            }
            outcome?;
        }
        Command::Batch {
            in_dir,
            out_dir,
            levels,
            base_faces,
            base,
            jobs,
            shard,
            timeout_per_mesh,
            canonical_order,
            no_snap,
            no_second_opinion,
            memory_limit,
            quiet,
        } => {
            let mut opts = shrinkwrap::batch::BatchOptions {
                levels,
                base_faces,
                base: base.into(),
                canonical_order,
                no_snap,
                no_second_opinion,
                memory_limit: gib_limit(memory_limit)?,
                ..Default::default()
            };
            if let Some(j) = jobs {
                opts.jobs = j;
            }
            if let Some(s) = shard {
                opts.shard = shrinkwrap::batch::parse_shard(&s)?;
            }
            if let Some(t) = timeout_per_mesh {
                if !(t > 0.0 && t.is_finite()) {
                    bail!("--timeout-per-mesh {t}: give a positive number of seconds");
                }
                opts.timeout = Some(std::time::Duration::from_secs_f64(t));
            }
            return run_batch(&in_dir, &out_dir, &opts, quiet);
        }
        Command::Render {
            input,
            output,
            size,
            view,
            sheet,
            input_mesh,
            no_wire,
            quiet,
        } => {
            run_render(RenderArgs {
                input,
                output,
                size,
                view,
                sheet,
                input_mesh,
                no_wire,
                quiet,
            })?;
        }
        Command::Demo { out, common } => {
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {}", out.display()))?;
            if let Some(report) = &common.report {
                io::check_writable(report)?;
            }
            let shape = shrinkwrap::shapes::demo_shape();
            let input = out.join("input.obj");
            io::write_mesh(&input, &shape)?;
            let (result, backend) = run_remesh(shape, &common, vec![])?;
            let report = common
                .report
                .clone()
                .unwrap_or_else(|| out.join("report.json"));
            let output = out.join("remeshed.obj");
            write_outputs(
                &result,
                &backend,
                &output,
                Some(&out.join("hierarchy")),
                Some(&report),
                &input,
            )?;
            if !common.quiet {
                print_summary(&result, &output);
                eprintln!(
                    "wrote {}/{{input.obj, remeshed.obj, report.json, hierarchy/}}",
                    out.display()
                );
            }
        }
        Command::Encode {
            hierarchy,
            output,
            predictor,
            bits,
            tangent_bits,
            packet_bytes,
            quiet,
        } => {
            let h = progressive::Hierarchy::read(&hierarchy)?;
            let opts = progressive::EncodeOptions {
                predictor: match predictor {
                    PredictorArg::Loop => progressive::Predictor::Loop,
                    PredictorArg::Butterfly => progressive::Predictor::Butterfly,
                },
                bits,
                tangent_bits,
                packet_bytes,
            };
            let enc = progressive::encode(&h, &opts)?;
            io::write_atomically(&output, |w: &mut dyn Write| w.write_all(&enc.bytes))?;
            if !quiet {
                eprintln!(
                    "{}: level {} ({} vertices), {} predictor, steps {:.3e} normal / {:.3e} tangential: header {} B, {} coefficients of {} slots in {} packets of {} B, {} B in all",
                    output.display(),
                    h.depth(),
                    h.finest.positions.len(),
                    opts.predictor.name(),
                    enc.steps[2],
                    enc.steps[0],
                    enc.header_bytes,
                    enc.coefficients,
                    enc.slots,
                    enc.packets,
                    packet_bytes,
                    enc.bytes.len()
                );
            }
        }
        Command::Decode {
            input,
            output,
            fraction,
            drop,
            shuffle,
            seed,
            level,
            quiet,
        } => {
            check_output_ext(&output)?;
            refuse_overwrite(&input, &output)?;
            let bytes = std::fs::read(&input)
                .with_context(|| format!("cannot read {}", input.display()))?;
            let stream = progressive::Stream::parse(&bytes)
                .with_context(|| format!("{}", input.display()))?;
            let mut packets = stream.packets.clone();
            let mut rng = seed ^ 0x5DEE_CE66_D1CE_5EED;
            let dropped = match drop {
                Some(p) if !(0.0..=1.0).contains(&p) => {
                    bail!("--drop {p}: give a probability from 0 to 1")
                }
                Some(p) => {
                    let before = packets.len();
                    packets.retain(|_| unit(&mut rng) >= p);
                    before - packets.len()
                }
                None => 0,
            };
            if shuffle {
                for i in (1..packets.len()).rev() {
                    let j = (splitmix(&mut rng) % (i as u64 + 1)) as usize;
                    packets.swap(i, j);
                }
            }
            let opts = progressive::DecodeOptions { level, fraction };
            let (mesh, rep) = progressive::decode(
                &stream.header,
                stream.stream_id,
                packets,
                stream.trailing,
                &opts,
            )?;
            io::write_mesh(&output, &mesh)?;
            if rep.packets_corrupt + rep.packets_invalid > 0 || rep.truncated_bytes > 0 {
                eprintln!(
                    "warning: skipped {} corrupt packets ({} failed their checksum, {} impossible contents){}",
                    rep.packets_corrupt + rep.packets_invalid,
                    rep.packets_corrupt,
                    rep.packets_invalid,
                    if rep.truncated_bytes > 0 {
                        format!(
                            " and a truncated last packet ({} bytes)",
                            rep.truncated_bytes
                        )
                    } else {
                        String::new()
                    }
                );
            }
            if !quiet {
                eprintln!(
                    "{}: level {} ({} vertices, {} faces) from {} of {} packets ({} beyond --fraction, {} dropped by --drop, {} duplicates, {} missing in all); {} of {} coefficients applied",
                    output.display(),
                    rep.level,
                    mesh.positions.len(),
                    mesh.faces.len(),
                    rep.packets_used,
                    rep.packets_in_stream,
                    rep.packets_beyond_fraction,
                    dropped,
                    rep.packets_duplicate,
                    rep.packets_missing(),
                    rep.coefficients_applied,
                    rep.coefficients_in_stream
                );
            }
        }
    }
    Ok(())
}

/// `{"kind", "message"}` of a failed remesh, for drivers: the library error's stable kind, or
/// `invalid_argument` for a problem with the command line itself.
fn write_error_report(path: &Path, e: &anyhow::Error) -> Result<()> {
    let kind = e
        .downcast_ref::<shrinkwrap::Error>()
        .map_or("invalid_argument", shrinkwrap::Error::kind);
    let json = serde_json::json!({ "kind": kind, "message": error_message(e) });
    io::write_atomically(path, |w: &mut dyn Write| {
        serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)?;
        writeln!(w)
    })?;
    Ok(())
}

fn run_batch(
    in_dir: &Path,
    out_dir: &Path,
    opts: &shrinkwrap::batch::BatchOptions,
    quiet: bool,
) -> Result<()> {
    let exe = std::env::current_exe().context("cannot find this program's own executable")?;
    let bar = if !quiet && std::io::stderr().is_terminal() {
        let b = ProgressBar::new(0);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} [{bar:30}] {pos}/{len} meshes, {elapsed} elapsed, ETA {eta}  {wide_msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(200));
        b
    } else {
        ProgressBar::hidden()
    };
    let progress = |row: Option<&shrinkwrap::batch::Row>, done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        if let Some(row) = row {
            bar.set_message(format!("{}: {}", row.path, row.status));
        }
    };
    let summary = shrinkwrap::batch::run(&exe, in_dir, out_dir, opts, &progress)?;
    bar.finish_and_clear();
    let failed: Vec<_> = summary.rows.iter().filter(|r| !r.succeeded()).collect();
    if !quiet {
        let count = |s: &str| summary.rows.iter().filter(|r| r.status == s).count();
        eprintln!(
            "{} meshes: {} ok, {} skipped (done earlier), {} failed; summary in {}",
            summary.rows.len(),
            count("ok"),
            count("skipped"),
            failed.len(),
            summary.csv.display()
        );
        for r in &failed {
            eprintln!("  {} {}: {}", r.status, r.path, r.message);
        }
    }
    if !failed.is_empty() {
        // The failures are in the summary; exit non-zero without a second message.
        std::process::exit(1);
    }
    Ok(())
}

struct RenderArgs {
    input: PathBuf,
    output: PathBuf,
    size: u32,
    view: String,
    sheet: bool,
    input_mesh: Option<PathBuf>,
    no_wire: bool,
    quiet: bool,
}

fn run_render(a: RenderArgs) -> Result<()> {
    use shrinkwrap::render::{self, Camera, RenderOptions};
    if !a
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!("output {} must end in .png", a.output.display());
    }
    let (az, el) = a
        .view
        .split_once(',')
        .and_then(|(x, y)| Some((x.trim().parse::<f32>().ok()?, y.trim().parse::<f32>().ok()?)))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .with_context(|| {
            format!(
                "--view {}: give AZIMUTH,ELEVATION in degrees, e.g. 30,20",
                a.view
            )
        })?;
    let opts = RenderOptions {
        size: a.size,
        azimuth_deg: az,
        elevation_deg: el,
        wireframe: !a.no_wire,
        ..Default::default()
    };
    // Read everything before starting the GPU, so that bad input fails fast.
    enum Job {
        Mesh(TriMesh),
        Level(render::HierarchyFiles),
        Sheet(render::HierarchyFiles, Option<TriMesh>),
    }
    let job = if a.input.is_dir() {
        let files = render::HierarchyFiles::find(&a.input)?;
        if a.sheet {
            let input_path = a.input_mesh.clone().or_else(|| files.input.clone());
            let input = match &input_path {
                Some(p) => Some(io::read_mesh(p)?.mesh),
                None => {
                    if !a.quiet {
                        eprintln!(
                            "note: no input mesh found beside {} (give --input-mesh); the sheet shows the levels only",
                            files.dir.display()
                        );
                    }
                    None
                }
            };
            Job::Sheet(files, input)
        } else {
            Job::Level(files)
        }
    } else {
        if a.sheet {
            bail!(
                "--sheet needs a hierarchy folder (written by `remesh --hierarchy DIR`), not the mesh file {}",
                a.input.display()
            );
        }
        Job::Mesh(io::read_mesh(&a.input)?.mesh)
    };
    let renderer = render::Renderer::new()?;
    let image = match job {
        Job::Mesh(mesh) => render::draw_plain(&renderer, &mesh, &Camera::fit(&mesh, &opts), &opts)?,
        Job::Level(files) => {
            let base = io::read_mesh(&files.levels[0])?.mesh;
            let m = files.finest();
            let level = files.read_level(m, base.faces.len())?;
            let patch = render::patch_colors(&base);
            render::draw_level(
                &renderer,
                &level,
                m,
                &patch,
                &Camera::fit(&level, &opts),
                &opts,
            )?
        }
        Job::Sheet(files, input) => render::sheet(&render::sheet_panels(
            &renderer,
            &files,
            input.as_ref(),
            &opts,
        )?),
    };
    render::write_png(&a.output, &image)?;
    if !a.quiet {
        eprintln!(
            "wrote {} ({}x{}) on {}",
            a.output.display(),
            image.width,
            image.height,
            renderer.adapter
        );
    }
    Ok(())
}

fn check_output_ext(output: &Path) -> Result<()> {
    match output
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("obj" | "ply") => Ok(()),
        _ => bail!("output {} must end in .obj or .ply", output.display()),
    }
}

fn refuse_overwrite(input: &Path, output: &Path) -> Result<()> {
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize())
        && a == b
    {
        bail!(
            "output {} is the input file; choose another output name",
            output.display()
        );
    }
    Ok(())
}

fn run_remesh(
    mesh: TriMesh,
    common: &Common,
    mut notes: Vec<String>,
) -> Result<(Remeshed, BackendReport)> {
    let selected = gpu::select(common.backend.into())?;
    if !common.quiet {
        eprintln!("{}", selected.message);
    }
    let mut opts = Options::default();
    opts.wrap.levels = common.levels;
    opts.base.target_faces = common.base_faces;
    opts.base.strategy = common.base.into();
    opts.wrap.sphere_shape_sweeps = common.shape_sweeps;
    opts.canonical_order = common.canonical_order;
    opts.wrap.snap = !common.no_snap;
    opts.skip_second_opinions = common.no_second_opinion;
    opts.memory_limit = gib_limit(common.memory_limit)?;
    let bar = Bars::new(!common.quiet && std::io::stderr().is_terminal());
    let progress = |stage: &str, done: usize, total: usize| bar.update(stage, done, total);
    let mut result = shrinkwrap::remesh(mesh, &opts, &*selected.kernels, &progress)?;
    bar.finish();
    notes.append(&mut result.summary.notes);
    result.summary.notes = notes;
    let backend = BackendReport {
        kind: selected.kind,
        adapter: selected.adapter,
        choice: selected.message,
    };
    Ok((result, backend))
}

/// `--memory-limit GIB` in bytes.
fn gib_limit(gib: Option<f64>) -> Result<Option<u64>> {
    match gib {
        Some(g) if !(g.is_finite() && g > 0.0) => {
            bail!("invalid option: --memory-limit {g}: give a positive number of GiB")
        }
        g => Ok(g.map(|g| (g * shrinkwrap::memory::GIB) as u64)),
    }
}

/// Progress on a terminal: one bar per stage.
struct Bars {
    enabled: bool,
    current: Mutex<Option<(String, ProgressBar)>>,
}

impl Bars {
    fn new(enabled: bool) -> Self {
        Self {
            enabled,
            current: Mutex::new(None),
        }
    }
    fn update(&self, stage: &str, done: usize, total: usize) {
        if !self.enabled {
            return;
        }
        let mut cur = self.current.lock().unwrap_or_else(|e| e.into_inner());
        if cur.as_ref().map(|c| c.0.as_str()) != Some(stage) {
            if let Some((_, b)) = cur.take() {
                b.finish_and_clear();
            }
            let b = ProgressBar::new(total as u64);
            b.set_style(
                ProgressStyle::with_template("{spinner} {msg:24} [{bar:30}] {pos}/{len} {elapsed}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.set_message(stage.to_string());
            b.enable_steady_tick(std::time::Duration::from_millis(120));
            *cur = Some((stage.to_string(), b));
        }
        if let Some((_, b)) = cur.as_ref() {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    }
    fn finish(&self) {
        if let Some((_, b)) = self
            .current
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            b.finish_and_clear();
        }
    }
}

/// The plain-text parameterization of S_m over S0 (format in README.md).
fn write_param(path: &Path, result: &Remeshed) -> Result<()> {
    let base_faces = result.summary.base_faces;
    let param = result.param();
    io::write_atomically(path, |w: &mut dyn Write| {
        writeln!(w, "# shrinkwrap parameterization 1")?;
        writeln!(
            w,
            "# for each vertex of the finest level, in order: base_face b0 b1 b2"
        )?;
        writeln!(
            w,
            "# (barycentric coordinates of the vertex in face base_face of level_0)"
        )?;
        writeln!(w, "vertices {} base_faces {}", param.len(), base_faces)?;
        for c in param {
            writeln!(w, "{} {} {} {}", c.face, c.bary[0], c.bary[1], c.bary[2])?;
        }
        Ok(())
    })?;
    Ok(())
}

/// Where `remesh` writes the parameterization of OUT.obj: OUT.param.txt.
fn param_path(output: &Path) -> PathBuf {
    output.with_extension("param.txt")
}

fn write_outputs(
    result: &Remeshed,
    backend: &BackendReport,
    output: &Path,
    hierarchy: Option<&Path>,
    report: Option<&Path>,
    input: &Path,
) -> Result<()> {
    if let Some(dir) = hierarchy {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for (k, level) in result.hierarchy.levels.iter().enumerate() {
            io::write_mesh(&dir.join(format!("level_{k}.obj")), level)?;
        }
        write_param(&dir.join("param.txt"), result)?;
    }
    io::write_mesh(output, result.finest())?;
    write_param(&param_path(output), result)?;
    if let Some(report) = report {
        let json = serde_json::json!({
            "input": input.display().to_string(),
            "output": output.display().to_string(),
            "backend": backend,
            "summary": result.summary,
        });
        io::write_atomically(report, |w: &mut dyn Write| {
            serde_json::to_writer_pretty(&mut *w, &json).map_err(std::io::Error::other)?;
            writeln!(w)
        })?;
    }
    Ok(())
}

fn print_summary(result: &Remeshed, output: &Path) {
    let s = &result.summary;
    for n in &s.notes {
        eprintln!("note: {n}");
    }
    let built = s.base_strategy.built();
    let kept = s.second_opinions.iter().find(|f| f.kept).map(|f| f.role);
    let mut how = match (kept, s.base_candidates.len()) {
        (Some(FinishedRole::RunnerUp), n) => {
            format!("{built}, runner-up of {n} candidates, kept on second opinion")
        }
        (Some(FinishedRole::LargerSampled), _) => format!("{built}, kept on second opinion"),
        (Some(FinishedRole::Unflipped), _) => {
            format!("{built}, without its intrinsic flips on second opinion")
        }
        (Some(FinishedRole::Covered), _) => {
            format!("{built}, finished again with the input's long edges covered on second opinion")
        }
        (Some(FinishedRole::Balanced), _) => {
            format!("{built}, finished again with patch balancing on second opinion")
        }
        (_, 0) => built.to_string(),
        (_, n) => format!("{built}, best of {n} candidates"),
    };
    if s.base_flips > 0 {
        how += &format!(", {}", counted(s.base_flips, "intrinsic flip"));
    }
    if s.base_pinned {
        how += ", vertices pinned";
    }
    if !s.repair_every_level {
        how += ", repair on the finest level only";
    }
    let snapped: usize = s.per_level.iter().map(|l| l.snapped).sum();
    let snapped = match (s.snap, snapped) {
        (false, _) => ", not snapped".to_string(),
        (true, 0) => String::new(),
        (true, 1) => ", 1 vertex snapped onto a corner or tip".to_string(),
        (true, n) => format!(", {n} vertices snapped onto corners and tips"),
    };
    eprintln!(
        "input {} vertices / {} faces -> base {} faces ({how}) -> level {}: {} vertices / {} faces{snapped} ({})",
        s.input_vertices,
        s.input_faces,
        s.base_faces,
        s.levels,
        s.output_vertices,
        s.output_faces,
        output.display()
    );
    if let Some(d) = &s.distances {
        eprintln!(
            "distance to input: Hausdorff {:.4}% RMS {:.5}% of the diagonal",
            d.hausdorff * 100.0,
            d.rms * 100.0
        );
    }
    eprintln!(
        "min angle: min {:.1}° 1st percentile {:.1}° mean {:.1}°; {} under 5°; {}; patch area CV {:.3}; sphere flips {}",
        s.angles.min_deg,
        s.angles.p1_deg,
        s.angles.mean_deg,
        s.angles.below_5deg,
        counted(s.folded_edges, "folded edge"),
        s.patch_area_cv,
        s.sphere_flips
    );
    let t = &s.seconds;
    let second = match s.second_opinions.len() {
        0 => String::new(),
        n => format!(
            ", {} more {} {:.2}s",
            n - 1,
            if n == 2 { "base" } else { "bases" },
            t.second_opinions
        ),
    };
    eprintln!(
        "time: validate {:.2}s, sphere {:.2}s, base {:.2}s (choice {:.2}s), shrink wrap {:.2}s, metrics {:.2}s{second}; backend {}",
        t.validate, t.parameterize, t.base_mesh, t.base_choice, t.shrink_wrap, t.metrics, s.backend
    );
}

/// splitmix64 step: the seeded generator of --drop and --shuffle.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit(state: &mut u64) -> f64 {
    (splitmix(state) >> 11) as f64 / (1u64 << 53) as f64
}
