//! The whole method, stage by stage: validate M, parameterize it over the sphere (Sect. 6),
//! grow the base mesh (Sect. 6), shrink-wrap level by level (Sect. 4, 7), and measure.

use crate::base::{self, BaseOptions};
use crate::kernels::Kernels;
use crate::mesh::validate;
use crate::metrics::{self, AngleStats, Distances};
use crate::sphere::{self, Distortion};
use crate::subdivide::BaseCoord;
use crate::wrap::{self, Hierarchy, LevelStats, Progress, Surfaces, WrapOptions};
use crate::{Error, Result, TriMesh};
use serde::Serialize;
use std::time::Instant;

/// Options of a remesh run, with documented defaults.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// The shrink-wrap loop (levels, steps, switch criterion).
    pub wrap: WrapOptions,
    /// The base mesh (target face count, equal-area tolerance).
    pub base: BaseOptions,
    /// Skip the (sampling) distance measurement in the report. Default false.
    pub skip_metrics: bool,
}

/// Seconds spent in each stage.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timings {
    pub validate: f64,
    pub parameterize: f64,
    pub base_mesh: f64,
    pub shrink_wrap: f64,
    pub metrics: f64,
}

/// Everything a run measured.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub input_vertices: usize,
    pub input_faces: usize,
    pub output_vertices: usize,
    pub output_faces: usize,
    pub levels: u32,
    pub base_faces: usize,
    pub base_splits: usize,
    /// Coefficient of variation of the base cells' areas on M, at the end of the base stage.
    pub base_cell_area_cv: f64,
    /// Coefficient of variation of the areas of the base patches on S_m.
    pub patch_area_cv: f64,
    pub sphere_flips: usize,
    pub sphere_distortion: Distortion,
    /// Distances between S_m and M, relative to M's bounding-box diagonal.
    pub distances: Option<Distances>,
    pub angles: AngleStats,
    /// Interior edges of S_m whose faces' normals meet at dot < -0.5.
    pub folded_edges: usize,
    pub backend: String,
    pub per_level: Vec<LevelStats>,
    pub seconds: Timings,
    pub notes: Vec<String>,
}

/// The result of a run.
pub struct Remeshed {
    /// The validated (possibly repaired) input M.
    pub input: TriMesh,
    pub hierarchy: Hierarchy,
    pub summary: Summary,
}

impl Remeshed {
    /// The finest level S_m.
    pub fn finest(&self) -> &TriMesh {
        self.hierarchy
            .levels
            .last()
            .expect("the hierarchy has level 0")
    }
    /// Base face and barycentric coordinates of every vertex of S_m.
    pub fn param(&self) -> &[BaseCoord] {
        &self.hierarchy.param.vertices
    }
}

/// Remesh `mesh` (validated first; safe repairs are noted in the summary).
pub fn remesh(
    mesh: TriMesh,
    opts: &Options,
    kernels: &dyn Kernels,
    progress: Progress,
) -> Result<Remeshed> {
    if opts.wrap.levels > 10 {
        return Err(Error::InvalidOption(format!(
            "--levels {} is too many: level 10 already has 4^10 = 1048576 faces per base face",
            opts.wrap.levels
        )));
    }
    if let Some(t) = opts.base.target_faces
        && (t < 20 || t % 2 != 0)
    {
        return Err(Error::InvalidOption(format!(
            "--base-faces {t}: a base mesh grows from the icosahedron's 20 faces by edge splits (+2 each); give an even number >= 20"
        )));
    }
    let mut timings = Timings::default();
    let t = Instant::now();
    progress("validate", 0, 1);
    let input_vertices = mesh.positions.len();
    let input_faces = mesh.faces.len();
    let (mesh, mut notes) = validate::validate(mesh)?;
    timings.validate = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress("sphere parameterization", 0, 1);
    let map = sphere::parameterize(&mesh)?;
    if map.flips > 0 {
        return Err(Error::Parameterization(format!(
            "{} flipped triangles on the sphere",
            map.flips
        )));
    }
    timings.parameterize = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress("base mesh", 0, 1);
    let surfaces = Surfaces::new(&mesh, &map.points);
    let base = base::build(&mesh, &map.points, &opts.base, &|pts| {
        surfaces.evaluate(kernels, pts)
    });
    timings.base_mesh = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let hierarchy = wrap::wrap(kernels, &surfaces, &base, &opts.wrap, progress)?;
    timings.shrink_wrap = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress("metrics", 0, 1);
    let finest = hierarchy.levels.last().expect("level 0 exists");
    let distances = (!opts.skip_metrics).then(|| metrics::surface_distances(&mesh, finest));
    let angles = metrics::angle_stats(finest);
    let folded_edges = metrics::folded_edges(finest, -0.5);
    let patch_area_cv = patch_area_cv(finest, base.faces.len());
    timings.metrics = t.elapsed().as_secs_f64();
    let fallbacks: usize = hierarchy
        .stats
        .iter()
        .map(|s| s.split_fallbacks + s.relax_fallbacks)
        .sum();
    if fallbacks > 0 {
        notes.push(format!(
            "{fallbacks} vertex moves or edge projections fell back (to the sphere domain, or to staying put); per level in the report"
        ));
    }
    let summary = Summary {
        input_vertices,
        input_faces,
        output_vertices: finest.positions.len(),
        output_faces: finest.faces.len(),
        levels: opts.wrap.levels,
        base_faces: base.faces.len(),
        base_splits: base.splits,
        base_cell_area_cv: base.cell_area_cv,
        patch_area_cv,
        sphere_flips: map.flips,
        sphere_distortion: map.distortion,
        distances,
        angles,
        folded_edges,
        backend: kernels.name(),
        per_level: hierarchy.stats.clone(),
        seconds: timings,
        notes,
    };
    Ok(Remeshed {
        input: mesh,
        hierarchy,
        summary,
    })
}

/// Coefficient of variation of the areas of the base patches of a level (faces 4^k·i ..
/// 4^k·(i+1) descend from base face i).
pub fn patch_area_cv(level: &TriMesh, base_faces: usize) -> f64 {
    let per = level.faces.len() / base_faces.max(1);
    let areas: Vec<f64> = (0..base_faces)
        .map(|b| (b * per..(b + 1) * per).map(|f| level.face_area(f)).sum())
        .collect();
    metrics::coefficient_of_variation(&areas)
}
