//! Reading OBJ, PLY, OFF, STL and writing OBJ, PLY. (Stub: being written.)
use crate::{Result, TriMesh};
use std::path::Path;

/// A mesh read from a file, with notes about what the reader did (e.g. fan triangulation).
pub struct Loaded {
    pub mesh: TriMesh,
    pub notes: Vec<String>,
}

/// Read a mesh by extension (.obj, .ply, .off, .stl).
pub fn read_mesh(_path: &Path) -> Result<Loaded> {
    unimplemented!()
}

/// Write a mesh by extension (.obj or .ply), atomically (temporary name, then rename).
pub fn write_mesh(_path: &Path, _mesh: &TriMesh) -> Result<()> {
    unimplemented!()
}
