//! Reading OBJ, PLY, OFF and STL; writing OBJ and PLY.
//!
//! The readers are small hand-written parsers over the whole file in memory: they never panic
//! on malformed input and never allocate more than a small multiple of the file size (counts
//! promised by a header are checked against the bytes that follow before anything is
//! allocated). Polygons are fan-triangulated, with a note. Only positions and faces are read;
//! connectivity comes from the position indices as they are in the file (STL, which has no
//! shared vertices, gets its connectivity by merging exactly equal positions).
//!
//! Output is written atomically: to a temporary file in the target folder, renamed at the end
//! ([`write_atomically`]), so no partial file is ever left behind.

mod obj;
mod off;
mod ply;
mod stl;
mod write;

pub use write::{write_obj, write_ply};

use crate::{Error, Result, TriMesh};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A mesh read from a file, with notes about what the reader did (e.g. fan triangulation).
#[derive(Clone, Debug)]
pub struct Loaded {
    pub mesh: TriMesh,
    pub notes: Vec<String>,
}

/// The mesh file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Obj,
    Ply,
    Off,
    Stl,
}

impl Format {
    /// The format for a file extension (case-insensitive), if it is one we read.
    pub fn from_extension(ext: &str) -> Option<Self> {
        match ext.to_ascii_lowercase().as_str() {
            "obj" => Some(Self::Obj),
            "ply" => Some(Self::Ply),
            "off" => Some(Self::Off),
            "stl" => Some(Self::Stl),
            _ => None,
        }
    }

    fn of_path(path: &Path) -> Result<Self> {
        path.extension()
            .and_then(|e| e.to_str())
            .and_then(Self::from_extension)
            .ok_or_else(|| Error::UnsupportedFormat {
                path: path.to_path_buf(),
            })
    }
}

/// Read a mesh by extension (.obj, .ply, .off, .stl; case-insensitive).
pub fn read_mesh(path: &Path) -> Result<Loaded> {
    if path.is_dir() {
        return Err(Error::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(
                "it is a folder; give a mesh file (for every mesh in a folder: shrinkwrap batch IN_DIR OUT_DIR)",
            ),
        });
    }
    let format = Format::of_path(path)?;
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_bytes(&bytes, format, path)
}

/// Read a mesh from bytes in memory; `ext` names the format ("obj", "ply", "off", "stl").
pub fn read_mesh_from_bytes(bytes: &[u8], ext: &str) -> Result<Loaded> {
    let path = PathBuf::from(format!("<memory>.{ext}"));
    let format = Format::from_extension(ext)
        .ok_or_else(|| Error::UnsupportedFormat { path: path.clone() })?;
    read_bytes(bytes, format, &path)
}

fn read_bytes(bytes: &[u8], format: Format, path: &Path) -> Result<Loaded> {
    let loaded = match format {
        Format::Obj => obj::read(bytes, path),
        Format::Ply => ply::read(bytes, path),
        Format::Off => off::read(bytes, path),
        Format::Stl => stl::read(bytes, path),
    }?;
    // A file without faces (a point cloud, or nothing at all) is no surface.
    if loaded.mesh.faces.is_empty() {
        return Err(Error::EmptyMesh {
            vertices: loaded.mesh.positions.len(),
            faces: 0,
        });
    }
    Ok(loaded)
}

/// Write a mesh by extension (.obj or .ply), atomically (temporary name, then rename).
/// PLY is binary little endian with float64 coordinates.
pub fn write_mesh(path: &Path, mesh: &TriMesh) -> Result<()> {
    match Format::of_path(path)? {
        Format::Obj => write_atomically(path, |w| write_obj(w, mesh)),
        Format::Ply => write_atomically(path, |w| write_ply(w, mesh, true)),
        _ => Err(Error::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// The folder a file is written into ("." for a bare file name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A temporary name beside `name` in `dir`, unique in this process (".NAME.PID.N.tmp").
fn temporary_beside(dir: &Path, name: &std::ffi::OsStr) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
    dir.join(tmp_name)
}

/// Create and remove a temporary file in `dir`, as [`write_atomically`] would.
fn probe_folder(dir: &Path, name: &std::ffi::OsStr) -> std::io::Result<()> {
    let tmp = temporary_beside(dir, name);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)?;
    std::fs::remove_file(&tmp)
}

/// Check, before any work, that [`write_atomically`] could write `path`: `path` is not a
/// folder, and its folder exists and takes a new file (one is created and removed at once).
/// A run that would end in "cannot write" fails here instead, in a moment.
pub fn check_writable(path: &Path) -> Result<()> {
    let werr = |source| Error::Write {
        path: path.to_path_buf(),
        source,
    };
    if path.is_dir() {
        return Err(werr(std::io::Error::other(
            "it is a folder; give a file name",
        )));
    }
    let name = path
        .file_name()
        .ok_or_else(|| werr(std::io::Error::other("the path names no file")))?;
    probe_folder(&folder_of(path), name).map_err(werr)
}

/// Check, before any work, that the folder `dir` can be written into once it is created
/// (`create_dir_all`): it is a folder if it exists, and its nearest existing ancestor takes a
/// new file.
pub fn check_folder_writable(dir: &Path) -> Result<()> {
    let werr = |source| Error::Write {
        path: dir.to_path_buf(),
        source,
    };
    if dir.exists() && !dir.is_dir() {
        return Err(werr(std::io::Error::other("it exists and is not a folder")));
    }
    let mut existing = dir.to_path_buf();
    while !existing.exists() {
        existing = folder_of(&existing);
    }
    probe_folder(&existing, std::ffi::OsStr::new("check")).map_err(werr)
}

/// Write a file atomically: `f` writes into a temporary file in the same folder, which is
/// renamed to `path` only when everything was written and flushed. On any error the temporary
/// file is removed and `path` is left as it was.
pub fn write_atomically(
    path: &Path,
    f: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
) -> Result<()> {
    let werr = |source| Error::Write {
        path: path.to_path_buf(),
        source,
    };
    let name = path
        .file_name()
        .ok_or_else(|| werr(std::io::Error::other("the path names no file")))?;
    let tmp = temporary_beside(&folder_of(path), name);

    let result = (|| -> std::io::Result<()> {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        f(&mut w)?;
        w.flush()?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(werr(e));
    }
    Ok(())
}

// ---- helpers shared by the readers ------------------------------------------------------------

pub(crate) fn parse_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Collects polygons as triangles: range-checks indices, fan-triangulates polygons.
pub(crate) struct FaceSink<'a> {
    pub faces: Vec<[u32; 3]>,
    path: &'a Path,
    vertices: usize,
    polygons: usize,
    fanned: usize,
}

impl<'a> FaceSink<'a> {
    pub fn new(path: &'a Path, vertices: usize, capacity: usize) -> Self {
        Self {
            faces: Vec::with_capacity(capacity),
            path,
            vertices,
            polygons: 0,
            fanned: 0,
        }
    }

    /// Add one polygon given by 0-based indices.
    pub fn push(&mut self, idx: &[i64]) -> Result<()> {
        let face = self.polygons;
        self.polygons += 1;
        if idx.len() < 3 {
            return Err(parse_err(
                self.path,
                format!(
                    "face {face} has {} vertices; a face needs at least 3",
                    idx.len()
                ),
            ));
        }
        for &i in idx {
            if i < 0 {
                return Err(parse_err(
                    self.path,
                    format!("face {face} has a negative vertex index {i}"),
                ));
            }
            if i as u64 >= self.vertices as u64 {
                return Err(Error::IndexOutOfRange {
                    face,
                    index: i as u64,
                    vertices: self.vertices,
                });
            }
        }
        if idx.len() > 3 {
            self.fanned += 1;
        }
        let a = idx[0] as u32;
        for w in idx[1..].windows(2) {
            self.faces.push([a, w[0] as u32, w[1] as u32]);
        }
        Ok(())
    }

    /// The note about fan triangulation, if any polygon had more than 3 corners.
    pub fn note(&self) -> Option<String> {
        (self.fanned > 0).then(|| {
            format!(
                "{} polygons with more than 3 corners were fan-triangulated ({} triangles in all)",
                self.fanned,
                self.faces.len()
            )
        })
    }
}

/// ASCII whitespace-separated tokens of a line.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

/// Lines of a byte buffer, with their 1-based numbers; a trailing '\r' is removed.
pub(crate) fn lines(bytes: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    bytes.split(|&b| b == b'\n').enumerate().map(|(i, l)| {
        let l = l.strip_suffix(b"\r").unwrap_or(l);
        (i + 1, l)
    })
}

pub(crate) fn parse_f64(t: &[u8]) -> Option<f64> {
    std::str::from_utf8(t).ok()?.parse().ok()
}

pub(crate) fn parse_i64(t: &[u8]) -> Option<i64> {
    std::str::from_utf8(t).ok()?.parse().ok()
}

/// Printable form of a token for messages (lossy, shortened).
pub(crate) fn show(t: &[u8]) -> String {
    let s = String::from_utf8_lossy(&t[..t.len().min(40)]).into_owned();
    if t.len() > 40 { format!("{s}...") } else { s }
}
