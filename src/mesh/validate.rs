//! Input validation and safe repairs (stub: being written).
use crate::{Result, TriMesh};

/// Check that the mesh is a closed, manifold, single-component, genus-0, finite, non-degenerate
/// triangle mesh; apply the silently-safe repairs. Returns the repaired mesh and notes.
pub fn validate(mesh: TriMesh) -> Result<(TriMesh, Vec<String>)> {
    Ok((mesh, vec![]))
}
