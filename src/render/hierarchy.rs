//! Finding the levels of a hierarchy folder (`level_0.obj` … `level_M.obj`, as written by
//! `remesh --hierarchy`, `demo` and `batch`) and, for the sheet, the input mesh beside it.

use crate::mesh::io;
use crate::{Error, Result, TriMesh};
use std::path::{Path, PathBuf};

/// The level files of a hierarchy folder, and the input mesh when it can be found.
#[derive(Clone, Debug)]
pub struct HierarchyFiles {
    /// The folder holding `level_k.obj`.
    pub dir: PathBuf,
    /// `levels[k]` is the path of level k; k = 0 … M without gaps.
    pub levels: Vec<PathBuf>,
    /// The input mesh: `input.obj` in the folder or its parent (the `demo` layout), else the
    /// `input` named by `report.json` in the folder or its parent (the `batch` layout).
    pub input: Option<PathBuf>,
}

impl HierarchyFiles {
    /// Look into `dir`, or into `dir/hierarchy` when `dir` is a `demo` or `batch` output
    /// folder.
    pub fn find(dir: &Path) -> Result<Self> {
        let dir = if !dir.join("level_0.obj").is_file() && dir.join("hierarchy").is_dir() {
            dir.join("hierarchy")
        } else {
            dir.to_path_buf()
        };
        let levels: Vec<PathBuf> = (0..)
            .map(|k| dir.join(format!("level_{k}.obj")))
            .take_while(|p| p.is_file())
            .collect();
        if levels.is_empty() {
            return Err(Error::NotAHierarchy {
                path: dir,
                message: "no level_0.obj here; give a mesh file or a folder written by `shrinkwrap remesh --hierarchy`".into(),
            });
        }
        let parent = dir.parent().map(Path::to_path_buf);
        let mut input = None;
        for d in std::iter::once(dir.clone()).chain(parent) {
            if d.join("input.obj").is_file() {
                input = Some(d.join("input.obj"));
                break;
            }
            let named = std::fs::read(d.join("report.json"))
                .ok()
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                .and_then(|r| r["input"].as_str().map(PathBuf::from));
            if let Some(p) = named.filter(|p| p.is_file()) {
                input = Some(p);
                break;
            }
        }
        Ok(Self { dir, levels, input })
    }

    /// The finest level's number M.
    pub fn finest(&self) -> usize {
        self.levels.len() - 1
    }

    /// Read level k and check that it has base_faces · 4^k faces.
    pub fn read_level(&self, k: usize, base_faces: usize) -> Result<TriMesh> {
        let mesh = io::read_mesh(&self.levels[k])?.mesh;
        let want = base_faces << (2 * k);
        if mesh.faces.len() != want {
            return Err(Error::NotAHierarchy {
                path: self.levels[k].clone(),
                message: format!(
                    "{} faces, but a level {k} over a base of {base_faces} faces has {want}; the folder mixes different runs",
                    mesh.faces.len()
                ),
            });
        }
        Ok(mesh)
    }
}
