//! Progressive transmission of a remesh (paper Sect. 8.1): the base mesh S0 first, then
//! detail coefficients — the difference between a vertex of S_m and its position predicted by
//! a subdivision rule from the coarser level — each indexed on its own, in fixed-size packets
//! with a checksum, so that packets may be lost, damaged or reordered.
//!
//! - [`predict`]: Loop and modified Butterfly prediction on closed meshes of any valence;
//! - [`frame`]: the local (tangent, tangent, normal) frame of a coefficient;
//! - [`mod@format`]: the stream layout (version 1, docs/STREAM.md);
//! - [`mod@encode`] / [`mod@decode`]: sender and receiver, sharing one reconstruction step.
//!
//! Departures from the paper are listed in [`mod@encode`]'s module docs: the levels sent are S_m's
//! own (its first V_k vertices), prediction is closed-loop, and the order is by importance.

pub mod bits;
pub mod decode;
pub mod encode;
pub mod format;
pub mod frame;
pub mod predict;

pub use decode::{DecodeOptions, DecodeReport, decode, decode_bytes};
pub use encode::{EncodeOptions, Encoded, encode};
pub use format::{Header, Stream, StreamError};
pub use predict::{Level, Predictor};

use crate::TriMesh;
use crate::mesh::io;
use std::path::{Path, PathBuf};

/// What the sender needs of a hierarchy: the connectivity of levels 0 … m−1 (checked to nest
/// by the 1-to-4 split) and the finest level S_m.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// Connectivity of levels 0 … m−1; level k's `next_faces` are level k+1's faces.
    pub levels: Vec<Level>,
    pub finest: TriMesh,
    /// Where it came from (for messages).
    pub source: PathBuf,
}

impl Hierarchy {
    /// From the base faces (over `base_vertices` vertices) and the finest level: checks that
    /// the base is a closed oriented manifold, and that `finest` is its m-fold 1-to-4 split
    /// with the numbering of [`crate::subdivide`].
    pub fn new(
        base_vertices: usize,
        base_faces: Vec<[u32; 3]>,
        finest: TriMesh,
        source: PathBuf,
    ) -> Result<Hierarchy, StreamError> {
        let err = |message: String| StreamError::Hierarchy {
            dir: source.clone(),
            message,
        };
        let base = Level::new(base_vertices, base_faces)
            .map_err(|e| err(format!("level_0 cannot be the base of a stream: {e}")))?;
        if let Some(v) = finest.positions.iter().position(|p| !p.is_finite()) {
            return Err(err(format!("vertex {v} of the finest level is not finite")));
        }
        let mut levels = vec![base];
        loop {
            let last = levels.last().unwrap();
            let (nv, nf) = (last.vertex_count, last.faces.len());
            if nf == finest.faces.len() {
                if last.faces != finest.faces || nv != finest.positions.len() {
                    return Err(err(format!(
                        "the finest level ({} vertices, {} faces) is not the subdivision of level_0 with the nesting convention (expected {nv} vertices and these faces in split order); give the folder written by `shrinkwrap remesh --hierarchy`",
                        finest.positions.len(),
                        finest.faces.len()
                    )));
                }
                levels.pop();
                break;
            }
            if nf > finest.faces.len() || levels.len() > 12 {
                return Err(err(format!(
                    "the finest level's {} faces are not level_0's {} faces times a power of 4",
                    finest.faces.len(),
                    levels[0].faces.len()
                )));
            }
            let next = last.refine().map_err(|e| err(e.to_string()))?;
            levels.push(next);
        }
        // `levels` now holds 0 … m (m = the finest); keep 0 … m−1 as predictors' inputs.
        if levels.is_empty() {
            // m = 0: keep the base so that the stream still has its connectivity.
            return Err(err(
                "the hierarchy has only level_0; encode at least one level (remesh with --levels ≥ 1)".into(),
            ));
        }
        Ok(Hierarchy {
            levels,
            finest,
            source,
        })
    }

    /// Read `DIR/level_0.obj` and the highest `DIR/level_M.obj` (levels are counted from 0 up
    /// to the first missing file), as written by `shrinkwrap remesh --hierarchy DIR`.
    pub fn read(dir: &Path) -> crate::Result<Hierarchy> {
        let path = |k: usize| dir.join(format!("level_{k}.obj"));
        if !path(0).is_file() {
            return Err(StreamError::Hierarchy {
                dir: dir.to_path_buf(),
                message: "no level_0.obj here; give the folder written by `shrinkwrap remesh --hierarchy DIR`".into(),
            }
            .into());
        }
        let mut m = 0;
        while path(m + 1).is_file() {
            m += 1;
        }
        let base = io::read_mesh(&path(0))?.mesh;
        let finest = io::read_mesh(&path(m))?.mesh;
        Ok(Hierarchy::new(
            base.positions.len(),
            base.faces,
            finest,
            dir.to_path_buf(),
        )?)
    }

    /// From the levels of a remesh run (`Remeshed::hierarchy.levels`).
    pub fn from_levels(levels: &[TriMesh]) -> Result<Hierarchy, StreamError> {
        let base = levels.first().ok_or_else(|| StreamError::Hierarchy {
            dir: PathBuf::from("<memory>"),
            message: "no levels".into(),
        })?;
        Hierarchy::new(
            base.positions.len(),
            base.faces.clone(),
            levels.last().unwrap().clone(),
            PathBuf::from("<memory>"),
        )
    }

    /// The finest level m.
    pub fn depth(&self) -> u32 {
        self.levels.len() as u32
    }
}
