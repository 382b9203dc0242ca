//! Batch conversion of a whole folder of meshes, one child process per mesh.
//!
//! Every mesh file under the input folder (recursively; `.obj .ply .off .stl`, any case; hidden
//! files and folders and the output folder itself are left out) is remeshed by running this
//! program's own `remesh` subcommand in a child process, so that a crash, a panic, runaway
//! memory or a timeout in one mesh is confined to that child: the batch kills it if need be,
//! records it and goes on.
//!
//! Each mesh gets one output folder, `OUT_DIR/<relative path of the input file>/` (the folder
//! is named like the file, extension included, so `a.obj` and `a.ply` never collide). The child
//! writes into a hidden sibling `.<name>.partial-<pid>`; the batch adds `batch.json` (the row of
//! the summary) and renames the folder into place only when the child succeeded. So a folder
//! named like a mesh is always a finished one, a kill at any moment leaves at most a partial
//! folder (removed by the next run), and a rerun skips every mesh whose folder exists (and
//! reports `output_exists` for one converted with other options, leaving it alone).
//!
//! `--shard K/N` keeps the files whose relative path (with `/` separators, UTF-8) hashes to
//! `fnv1a64(path) % N == K` (K counts from 0): a stable 1/N of the dataset that does not depend
//! on the listing order, the machine or the other files, so that N independent jobs (a Slurm
//! array, Kubernetes indexed jobs, GNU parallel) cover the dataset exactly once.

use crate::base::BaseStrategy;
use crate::mesh::io::{Format, write_atomically};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Options of a batch run.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// Subdivision levels m of every mesh (at most 10).
    pub levels: u32,
    /// Target base-mesh face count, passed on as `--base-faces` (None: per `--base`).
    pub base_faces: Option<usize>,
    /// How each base mesh is built, passed on as `--base`. Default [`BaseStrategy::Auto`].
    pub base: BaseStrategy,
    /// Meshes converted at once (child processes). Default: the number of CPU cores.
    pub jobs: usize,
    /// This job's share of the files, `(k, n)` with `k < n`. Default `(0, 1)`: all files.
    pub shard: (u64, u64),
    /// Wall-clock limit of one mesh; its child is killed after it. Default: none.
    pub timeout: Option<Duration>,
    /// Passed on as `--canonical-order`. Default false.
    pub canonical_order: bool,
    /// Passed on as `--no-snap`. Default false.
    pub no_snap: bool,
    /// Passed on as `--no-second-opinion`. Default false.
    pub no_second_opinion: bool,
    /// Memory all the meshes converted at once may use together, bytes; each child gets an
    /// equal share as its `--memory-limit`, so that `jobs` large meshes are not killed for
    /// memory together. Default `None`: what the system has available when the batch starts
    /// ([`crate::memory::available`]; no limit where that is unknown).
    pub memory_limit: Option<u64>,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self {
            levels: 5,
            base_faces: None,
            base: BaseStrategy::Auto,
            jobs: std::thread::available_parallelism().map_or(1, |n| n.get()),
            shard: (0, 1),
            timeout: None,
            canonical_order: false,
            no_snap: false,
            no_second_opinion: false,
            memory_limit: None,
        }
    }
}

/// One row of `summary.csv`: one input file. Distances are relative to the input's
/// bounding-box diagonal (as in the remesh report); empty fields where a value is unknown.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Path of the input file relative to the input folder, `/`-separated.
    pub path: String,
    /// `ok`, `skipped` (done by an earlier run), `timeout`, `crashed`, or the error kind of
    /// the failure ([`Error::kind`], e.g. `not_closed`).
    pub status: String,
    /// The error message, or the notes of a successful run.
    pub message: String,
    pub faces_in: Option<usize>,
    pub faces_out: Option<usize>,
    pub base_faces: Option<usize>,
    pub hausdorff: Option<f64>,
    pub rms: Option<f64>,
    pub min_angle_p1_deg: Option<f64>,
    /// Faces of the result with an angle under 5°, its folded edges and its base-patch area
    /// CV (the report's `angles.below_5deg`, `folded_edges`, `patch_area_cv`). Absent from the
    /// rows of runs before these columns, which read as empty.
    #[serde(default)]
    pub below_5deg: Option<usize>,
    #[serde(default)]
    pub folded_edges: Option<usize>,
    #[serde(default)]
    pub patch_area_cv: Option<f64>,
    /// Wall-clock seconds of the conversion (for `skipped`: of the earlier run).
    pub seconds: f64,
}

impl Row {
    /// Whether the mesh has a finished output folder (converted now or earlier).
    pub fn succeeded(&self) -> bool {
        self.status == "ok" || self.status == "skipped"
    }

    fn failed(path: &str, status: &str, message: String, seconds: f64) -> Self {
        Self {
            path: path.to_string(),
            status: status.to_string(),
            message,
            faces_in: None,
            faces_out: None,
            base_faces: None,
            hausdorff: None,
            rms: None,
            min_angle_p1_deg: None,
            below_5deg: None,
            folded_edges: None,
            patch_area_cv: None,
            seconds,
        }
    }
}

/// What a batch run did.
#[derive(Clone, Debug)]
pub struct BatchSummary {
    /// One row per selected input file, in the order of their relative paths.
    pub rows: Vec<Row>,
    /// Where the summary was written.
    pub csv: PathBuf,
}

impl BatchSummary {
    /// True when every mesh has a finished output (the exit status is 0 only then).
    pub fn all_succeeded(&self) -> bool {
        self.rows.iter().all(Row::succeeded)
    }
}

/// 64-bit FNV-1a: the stable hash of `--shard`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Whether the relative path `rel` (`/`-separated) belongs to shard `k` of `n`.
pub fn in_shard(rel: &str, (k, n): (u64, u64)) -> bool {
    fnv1a64(rel.as_bytes()) % n == k
}

/// Parse `K/N` (K counts from 0, K < N).
pub fn parse_shard(s: &str) -> Result<(u64, u64)> {
    let bad = |why: &str| {
        Error::InvalidOption(format!(
            "--shard {s}: {why}; give K/N with 0 <= K < N, e.g. 0/4 … 3/4"
        ))
    };
    let (k, n) = s.split_once('/').ok_or_else(|| bad("no '/'"))?;
    let k: u64 = k.trim().parse().map_err(|_| bad("K is not a number"))?;
    let n: u64 = n.trim().parse().map_err(|_| bad("N is not a number"))?;
    if n == 0 {
        return Err(bad("N must be at least 1"));
    }
    if k >= n {
        return Err(bad("K counts from 0 and must be below N"));
    }
    Ok((k, n))
}

/// The mesh files under `in_dir` as sorted `/`-separated relative paths, leaving out hidden
/// entries and `exclude` (the output folder, when it lies inside the input folder).
pub fn list_meshes(in_dir: &Path, exclude: Option<&Path>) -> Result<Vec<String>> {
    let io_err = |path: &Path, source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    if !in_dir.is_dir() {
        return Err(io_err(
            in_dir,
            std::io::Error::new(std::io::ErrorKind::NotFound, "not a folder"),
        ));
    }
    let exclude = exclude.and_then(|p| p.canonicalize().ok());
    let walker = walkdir::WalkDir::new(in_dir)
        .sort_by_file_name()
        .into_iter()
        .filter_entry(|e| {
            let hidden = e.depth() > 0 && e.file_name().to_string_lossy().starts_with('.');
            let excluded = exclude.as_ref().is_some_and(|x| {
                e.file_type().is_dir() && e.path().canonicalize().ok().as_ref() == Some(x)
            });
            !hidden && !excluded
        });
    let mut out = Vec::new();
    for entry in walker {
        let entry = entry.map_err(|e| {
            let path = e.path().unwrap_or(in_dir).to_path_buf();
            io_err(&path, e.into())
        })?;
        let is_mesh = entry
            .path()
            .extension()
            .and_then(|e| e.to_str())
            .and_then(Format::from_extension)
            .is_some();
        if !is_mesh || !entry.path().is_file() {
            continue;
        }
        let rel = entry
            .path()
            .strip_prefix(in_dir)
            .expect("walkdir yields paths under its root");
        let parts: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        out.push(parts.join("/"));
    }
    out.sort();
    Ok(out)
}

/// The file name of the summary: `summary.csv`, or `summary-K-of-N.csv` for a shard.
pub fn summary_name((k, n): (u64, u64)) -> String {
    if n == 1 {
        "summary.csv".to_string()
    } else {
        format!("summary-{k}-of-{n}.csv")
    }
}

/// Convert every selected mesh under `in_dir` into `out_dir` by running `exe remesh …` per
/// mesh; `progress(None, 0, total)` is called once the files are listed, then
/// `progress(Some(row), done, total)` as each mesh finishes. Writes the summary CSV
/// (atomically) and returns its rows; the per-mesh failures are rows, not errors.
pub fn run(
    exe: &Path,
    in_dir: &Path,
    out_dir: &Path,
    opts: &BatchOptions,
    progress: &(dyn Fn(Option<&Row>, usize, usize) + Sync),
) -> Result<BatchSummary> {
    if opts.levels > 10 {
        return Err(Error::InvalidOption(format!(
            "--levels {} is too many: level 10 already has 4^10 = 1048576 faces per base face",
            opts.levels
        )));
    }
    if opts.jobs == 0 {
        return Err(Error::InvalidOption("--jobs must be at least 1".into()));
    }
    let (k, n) = opts.shard;
    if n == 0 || k >= n {
        return Err(Error::InvalidOption(format!(
            "--shard {k}/{n}: give K/N with 0 <= K < N"
        )));
    }
    // Absolute, so that each report names its input wherever the batch was started.
    let in_dir = &in_dir.canonicalize().map_err(|source| Error::Io {
        path: in_dir.to_path_buf(),
        source,
    })?;
    std::fs::create_dir_all(out_dir).map_err(|source| Error::Write {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let all = list_meshes(in_dir, Some(out_dir))?;
    if all.is_empty() {
        return Err(Error::Io {
            path: in_dir.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "no mesh files (.obj .ply .off .stl) in this folder or below",
            ),
        });
    }
    let files: Vec<String> = all
        .into_iter()
        .filter(|rel| in_shard(rel, opts.shard))
        .collect();

    progress(None, 0, files.len());
    // Each child gets an equal share of the cores for its own threads.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / opts.jobs).max(1);
    // And an equal share of the memory.
    let sharing = opts.jobs.min(files.len()).max(1);
    let memory = opts
        .memory_limit
        .or_else(crate::memory::available)
        .map(|m| m / sharing as u64);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let rows: Mutex<Vec<Option<Row>>> = Mutex::new(vec![None; files.len()]);
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.min(files.len()) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(rel) = files.get(i) else { break };
                    let job = Job {
                        exe,
                        input: in_dir.join(rel),
                        rel,
                        out_dir,
                        opts,
                        threads,
                        memory,
                        sharing,
                    };
                    let row = job.run();
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(Some(&row), d, files.len());
                    rows.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(row);
                }
            });
        }
    });
    let rows: Vec<Row> = rows
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every file was processed"))
        .collect();

    let csv_path = out_dir.join(summary_name(opts.shard));
    write_atomically(&csv_path, |w| {
        let mut csv = csv::Writer::from_writer(w);
        for row in &rows {
            csv.serialize(row).map_err(std::io::Error::other)?;
        }
        csv.flush()
    })?;
    Ok(BatchSummary {
        rows,
        csv: csv_path,
    })
}

/// Read the rows of a summary CSV written by [`run`].
pub fn read_summary(path: &Path) -> Result<Vec<Row>> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    reader
        .deserialize()
        .collect::<std::result::Result<Vec<Row>, _>>()
        .map_err(|e| Error::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// The conversion of one mesh.
struct Job<'a> {
    exe: &'a Path,
    input: PathBuf,
    rel: &'a str,
    out_dir: &'a Path,
    opts: &'a BatchOptions,
    threads: usize,
    /// This child's share of the memory, bytes (passed as `--memory-limit`).
    memory: Option<u64>,
    /// How many children share the memory.
    sharing: usize,
}

/// The name of the marker file that a finished output folder holds.
const MARKER: &str = "batch.json";

/// The contents of [`MARKER`]: the summary row and the options the mesh was converted with.
#[derive(Serialize, Deserialize)]
struct Marker {
    levels: u32,
    base_faces: Option<usize>,
    /// Missing in markers written before `--base` existed, when every base was grown.
    #[serde(default = "grown")]
    base: BaseStrategy,
    /// Missing in markers written before `--canonical-order` existed (it was off).
    #[serde(default)]
    canonical_order: bool,
    /// Missing in markers written before `--no-snap` existed (the snap was on).
    #[serde(default)]
    no_snap: bool,
    /// Missing in markers written before `--no-second-opinion` existed (there were none).
    #[serde(default)]
    no_second_opinion: bool,
    row: Row,
}

fn grown() -> BaseStrategy {
    BaseStrategy::Grow
}

impl Job<'_> {
    fn run(&self) -> Row {
        let start = Instant::now();
        let fail = |status: &str, message: String| {
            Row::failed(self.rel, status, message, start.elapsed().as_secs_f64())
        };
        let target = self.out_dir.join(self.rel);
        if target.exists() {
            let marker = std::fs::read(target.join(MARKER))
                .ok()
                .and_then(|b| serde_json::from_slice::<Marker>(&b).ok());
            return match marker {
                Some(m)
                    if (
                        m.levels,
                        m.base_faces,
                        m.base,
                        m.canonical_order,
                        m.no_snap,
                        m.no_second_opinion,
                    ) == (
                        self.opts.levels,
                        self.opts.base_faces,
                        self.opts.base,
                        self.opts.canonical_order,
                        self.opts.no_snap,
                        self.opts.no_second_opinion,
                    ) =>
                {
                    Row {
                        status: "skipped".into(),
                        message: "done in an earlier run".into(),
                        ..m.row
                    }
                }
                Some(m) => fail(
                    "output_exists",
                    format!(
                        "{} was converted with --levels {}{} --base {}{}{}{}; remove it (or choose another OUT_DIR) to convert it with these options",
                        target.display(),
                        m.levels,
                        m.base_faces
                            .map_or(String::new(), |b| format!(" --base-faces {b}")),
                        m.base.name(),
                        if m.canonical_order {
                            " --canonical-order"
                        } else {
                            ""
                        },
                        if m.no_snap { " --no-snap" } else { "" },
                        if m.no_second_opinion {
                            " --no-second-opinion"
                        } else {
                            ""
                        }
                    ),
                ),
                None => fail(
                    "output_exists",
                    format!(
                        "{} exists but is no finished batch output (no {MARKER}); remove it to convert this mesh again",
                        target.display()
                    ),
                ),
            };
        }
        let parent = target.parent().expect("the target lies in out_dir");
        let name = target
            .file_name()
            .expect("a mesh path names a file")
            .to_string_lossy()
            .into_owned();
        if let Err(e) = std::fs::create_dir_all(parent) {
            return fail("write", format!("cannot create {}: {e}", parent.display()));
        }
        remove_partials(parent, &name);
        let partial = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if let Err(e) = std::fs::create_dir(&partial) {
            return fail("write", format!("cannot create {}: {e}", partial.display()));
        }
        let row = self.convert(&partial, start);
        let finished = if row.status == "ok" {
            // An empty log is noise in a finished folder.
            let log = partial.join("stderr.txt");
            if std::fs::metadata(&log).is_ok_and(|m| m.len() == 0) {
                let _ = std::fs::remove_file(&log);
            }
            let marker = Marker {
                levels: self.opts.levels,
                base_faces: self.opts.base_faces,
                base: self.opts.base,
                canonical_order: self.opts.canonical_order,
                no_snap: self.opts.no_snap,
                no_second_opinion: self.opts.no_second_opinion,
                row,
            };
            let bytes = serde_json::to_vec_pretty(&marker).expect("a marker serializes");
            let row = marker.row;
            write_atomically(&partial.join(MARKER), |w| w.write_all(&bytes))
                .and_then(|()| {
                    std::fs::rename(&partial, &target).map_err(|source| Error::Write {
                        path: target.clone(),
                        source,
                    })
                })
                .map(|()| row)
                .unwrap_or_else(|e| fail(e.kind(), e.to_string()))
        } else {
            row
        };
        if !finished.succeeded() {
            let _ = std::fs::remove_dir_all(&partial);
        }
        finished
    }

    /// Run the child into `dir` and turn its outcome into a row.
    fn convert(&self, dir: &Path, start: Instant) -> Row {
        let fail = |status: &str, message: String| {
            Row::failed(self.rel, status, message, start.elapsed().as_secs_f64())
        };
        let stderr_path = dir.join("stderr.txt");
        let stderr = match std::fs::File::create(&stderr_path) {
            Ok(f) => f,
            Err(e) => {
                return fail(
                    "write",
                    format!("cannot create {}: {e}", stderr_path.display()),
                );
            }
        };
        let mut cmd = Command::new(self.exe);
        cmd.arg("remesh")
            .arg(&self.input)
            .arg("-o")
            .arg(dir.join("remeshed.obj"))
            .arg("--hierarchy")
            .arg(dir.join("hierarchy"))
            .arg("--report")
            .arg(dir.join("report.json"))
            .arg("--error-report")
            .arg(dir.join("error.json"))
            .arg("--levels")
            .arg(self.opts.levels.to_string())
            .arg("--base")
            .arg(self.opts.base.name())
            .arg("--quiet")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr);
        if let Some(b) = self.opts.base_faces {
            cmd.arg("--base-faces").arg(b.to_string());
        }
        if self.opts.canonical_order {
            cmd.arg("--canonical-order");
        }
        if self.opts.no_snap {
            cmd.arg("--no-snap");
        }
        if self.opts.no_second_opinion {
            cmd.arg("--no-second-opinion");
        }
        if let Some(m) = self.memory {
            cmd.arg("--memory-limit")
                .arg(format!("{:.6}", m as f64 / crate::memory::GIB));
        }
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            cmd.env("RAYON_NUM_THREADS", self.threads.to_string());
        }
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                return fail(
                    "crashed",
                    format!("cannot start {}: {e}", self.exe.display()),
                );
            }
        };
        let status = loop {
            match child.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) => {}
                Err(e) => return fail("crashed", format!("cannot wait for the child: {e}")),
            }
            if let Some(limit) = self.opts.timeout
                && start.elapsed() > limit
            {
                let _ = child.kill();
                let _ = child.wait();
                return fail(
                    "timeout",
                    format!(
                        "killed after {:.1} s (--timeout-per-mesh {})",
                        start.elapsed().as_secs_f64(),
                        limit.as_secs_f64()
                    ),
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let seconds = start.elapsed().as_secs_f64();
        if status.success() {
            return match std::fs::read(dir.join("report.json"))
                .ok()
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            {
                Some(report) => row_of_report(self.rel, &report["summary"], seconds),
                None => fail("crashed", "the child exited 0 but wrote no report".into()),
            };
        }
        if let Some(err) = std::fs::read(dir.join("error.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        {
            let kind = err["kind"].as_str().unwrap_or("error");
            let mut message = err["message"].as_str().unwrap_or("").to_string();
            // The child's limit is this batch's share; say so, and what else helps.
            if kind == "too_large" && self.sharing > 1 {
                message.push_str(&format!(
                    " (the limit is this mesh's share, 1/{}, of the batch's memory; fewer --jobs give each mesh more)",
                    self.sharing
                ));
            }
            return fail(kind, message);
        }
        let tail = std::fs::read_to_string(&stderr_path)
            .unwrap_or_default()
            .lines()
            .filter(|l| !l.trim().is_empty())
            .take(3)
            .collect::<Vec<_>>()
            .join(" | ");
        fail("crashed", format!("{}: {tail}", describe(status)))
    }
}

/// Remove partial folders of `name` left in `parent` by killed runs.
fn remove_partials(parent: &Path, name: &str) {
    let prefix = format!(".{name}.partial-");
    if let Ok(entries) = std::fs::read_dir(parent) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
}

fn describe(status: std::process::ExitStatus) -> String {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = status.signal() {
            let hint = if sig == 9 {
                " (SIGKILL: out of memory?)"
            } else {
                ""
            };
            return format!("killed by signal {sig}{hint}");
        }
    }
    match status.code() {
        Some(101) => "panicked (exit status 101)".into(),
        Some(c) => format!("exit status {c}"),
        None => "ended without an exit status".into(),
    }
}

fn row_of_report(rel: &str, s: &serde_json::Value, seconds: f64) -> Row {
    let count = |k: &str| s[k].as_u64().map(|v| v as usize);
    let notes: Vec<&str> = s["notes"]
        .as_array()
        .map(|a| a.iter().filter_map(|n| n.as_str()).collect())
        .unwrap_or_default();
    Row {
        path: rel.to_string(),
        status: "ok".into(),
        message: notes.join("; "),
        faces_in: count("input_faces"),
        faces_out: count("output_faces"),
        base_faces: count("base_faces"),
        hausdorff: s["distances"]["hausdorff"].as_f64(),
        rms: s["distances"]["rms"].as_f64(),
        min_angle_p1_deg: s["angles"]["p1_deg"].as_f64(),
        below_5deg: s["angles"]["below_5deg"].as_u64().map(|v| v as usize),
        folded_edges: count("folded_edges"),
        patch_area_cv: s["patch_area_cv"].as_f64(),
        seconds,
    }
}
