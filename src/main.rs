//! The `shrinkwrap` command line: `remesh` a mesh file, or run the built-in `demo`.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use shrinkwrap::gpu::{self, Backend};
use shrinkwrap::mesh::io;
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
        #[command(flatten)]
        common: Common,
    },
    /// Build a non-star-shaped test shape in code, remesh it, and write everything to DIR.
    Demo {
        #[arg(long, value_name = "DIR", default_value = "shrinkwrap-demo")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
}

#[derive(Args)]
struct Common {
    /// Subdivision levels m: S_m has base_faces · 4^m faces.
    #[arg(short, long, default_value_t = 5)]
    levels: u32,
    /// Target face count of the base mesh S0 (even, >= 20). Default: grow until the base cells
    /// have near equal area, at most 128 faces.
    #[arg(long, value_name = "N")]
    base_faces: Option<usize>,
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
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        // Our errors already name their cause; print a cause only where it adds something.
        let mut msg = e.to_string();
        for cause in e.chain().skip(1) {
            let c = cause.to_string();
            if !msg.contains(&c) {
                msg = format!("{msg}: {c}");
            }
        }
        eprintln!("error: {msg}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Remesh {
            input,
            output,
            hierarchy,
            common,
        } => {
            check_output_ext(&output)?;
            refuse_overwrite(&input, &output)?;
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
        }
        Command::Demo { out, common } => {
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {}", out.display()))?;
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
    let param_path = output.with_extension("param.txt");
    write_param(&param_path, result)?;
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
    eprintln!(
        "input {} vertices / {} faces -> base {} faces -> level {}: {} vertices / {} faces ({})",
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
        "min angle: min {:.1}° 1st percentile {:.1}° mean {:.1}°; {} under 5°; {} folded edges; patch area CV {:.3}; sphere flips {}",
        s.angles.min_deg,
        s.angles.p1_deg,
        s.angles.mean_deg,
        s.angles.below_5deg,
        s.folded_edges,
        s.patch_area_cv,
        s.sphere_flips
    );
    let t = &s.seconds;
    eprintln!(
        "time: validate {:.2}s, sphere {:.2}s, base {:.2}s, shrink wrap {:.2}s, metrics {:.2}s; backend {}",
        t.validate, t.parameterize, t.base_mesh, t.shrink_wrap, t.metrics, s.backend
    );
}
