//! Distances and shape statistics of a remeshing result.
//!
//! Not part of the paper: these are the measures used to judge a result. They are meant to agree
//! with the independent script `shared/tools/quality.py` (trimesh based):
//! - [`closest`]: exact closest point on a triangle mesh, accelerated by an obvhs `Bvh2`;
//! - [`distances`]: two-sided surface distances (Hausdorff, RMS) relative to the reference
//!   mesh's bounding-box diagonal, from area-proportional samples plus all vertices;
//! - [`stats`]: per-triangle angle statistics, folded edges, coefficient of variation;
//! - [`patches`]: the shapes of the base patches on a level (strips hold the slivers);
//! - [`thickness`]: how much of M is a tube thinner than a base patch (why slivers are left).

pub mod closest;
pub mod distances;
pub mod patches;
pub mod stats;
pub mod thickness;

pub use closest::{ClosestPoint, Hit, closest_point_on_triangle};
pub use distances::{
    DistanceOptions, Distances, sample_surface, surface_distances, surface_distances_with,
    vertex_hausdorff,
};
pub use patches::{StripReport, strip_report};
pub use stats::{AngleStats, angle_stats, coefficient_of_variation, folded_edges};
pub use thickness::{ThinParts, ThinReport};
