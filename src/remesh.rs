//! The whole method, stage by stage: validate M, parameterize it over the sphere (Sect. 6),
//! grow the base mesh (Sect. 6), shrink-wrap level by level (Sect. 4, 7), and measure. Where
//! the result misses a fidelity goal, other bases are finished too and the best result is
//! kept ([`Summary::second_opinions`]; not in the paper).

use crate::base::{self, BaseMesh, BaseOptions, BaseStrategy};
use crate::kernels::Kernels;
use crate::mesh::validate;
use crate::metrics::{self, AngleStats, Distances, StripReport, ThinParts, ThinReport};
use crate::sphere::{self, Distortion};
use crate::subdivide::BaseCoord;
use crate::wrap::{Hierarchy, LevelStats, Progress, Surfaces, WrapOptions, Wrapping};
use crate::{Error, Result, TriMesh};
use rayon::prelude::*;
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
    /// Renumber M by its geometry before any work ([`canonical_order`]), so that the result
    /// does not depend on the order of its vertices and faces in the file. Default false: the
    /// method is sensitive to small changes of its input, and with a different order the same
    /// shape gives a different, equally valid result (measured in README "Results").
    pub canonical_order: bool,
    /// Memory the run may use, in bytes. The run is refused ([`Error::TooLarge`]) once the
    /// base is chosen if its estimate ([`crate::memory::estimate`]) is larger. Default `None`:
    /// what the system has available ([`crate::memory::available`]).
    pub memory_limit: Option<u64>,
    /// Do not finish other bases when the result misses a fidelity goal
    /// ([`Summary::second_opinions`]). Default false.
    pub skip_second_opinions: bool,
}

/// Seconds spent in each stage.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timings {
    pub validate: f64,
    pub parameterize: f64,
    pub base_mesh: f64,
    /// Shrink-wrapping the candidate bases to the probe level (`BaseStrategy::Auto`).
    pub base_choice: f64,
    pub shrink_wrap: f64,
    pub metrics: f64,
    /// Finishing and measuring other bases ([`Summary::second_opinions`]); 0 when none was.
    pub second_opinions: f64,
}

/// Everything a run measured.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub input_vertices: usize,
    pub input_faces: usize,
    /// Flat 1-to-4 splits of the input before the sphere map (0 when it had at least
    /// [`working_faces`] faces).
    pub input_refined: u32,
    pub output_vertices: usize,
    pub output_faces: usize,
    pub levels: u32,
    pub base_faces: usize,
    /// How S0 was built: `grow` (the paper's) or `sample`.
    pub base_strategy: BaseStrategy,
    /// The candidates measured when the base was chosen (empty when there was one).
    pub base_candidates: Vec<BaseCandidate>,
    /// S0's vertices were kept where the base stage put them, on every level.
    pub base_pinned: bool,
    /// Intrinsic Delaunay flips applied to the chosen base ([`base::intrinsic_flips`]).
    pub base_flips: usize,
    /// M was renumbered by its geometry first (`Options::canonical_order`).
    pub canonical_order: bool,
    /// The finest level was snapped onto M's corners and tips (`WrapOptions::snap`; the
    /// count per level is `per_level[].snapped`).
    pub snap: bool,
    /// The repair of slivers and folds ran after every level
    /// (`WrapOptions::repair_every_level`), not only on the finest.
    pub repair_every_level: bool,
    /// γ of the patch balancing the written result was made with (`WrapOptions::patch_balance`;
    /// [`PATCH_BALANCE`] where the second opinion [`FinishedRole::Balanced`] was kept).
    pub patch_balance: f32,
    /// Whether the points along M's long edges were kept under the coverage bound in the
    /// written result (`WrapOptions::cover_edges`; true where the second opinion
    /// [`FinishedRole::Covered`] was kept).
    pub cover_edges: bool,
    /// The chosen base probed with the repair after every level, when there was a choice
    /// and the option was on; the repair is kept on every level if this meets as many
    /// fidelity goals as the chosen candidate's probe.
    pub repair_probe: Option<BaseCandidate>,
    /// When the chosen base's result missed a fidelity goal on the finest level: that result
    /// and the others finished after it (the base choice's runner-up, then a sampled base of
    /// [`LARGER_SAMPLED_FACES`] faces, then the best of these with patch balancing
    /// ([`PATCH_BALANCE`]), then the best so far without its intrinsic flips, then the best
    /// so far with M's long edges covered, each while a goal was still missed), `kept` marking
    /// the one written. Empty when the chosen base met every fidelity goal, or when there was
    /// no other base to finish.
    pub second_opinions: Vec<FinishedBase>,
    pub base_splits: usize,
    /// Coefficient of variation of the base cells' areas on M, at the end of the base stage.
    pub base_cell_area_cv: f64,
    /// Where the base written was grown again without Delaunay flips because the growth with
    /// them ended at the face limit with unequal cells (`base::build`): the cell-area CV
    /// that growth ended at. `None` otherwise.
    pub base_flipped_cv: Option<f64>,
    /// Coefficient of variation of the areas of the base patches on S_m.
    pub patch_area_cv: f64,
    pub sphere_flips: usize,
    pub sphere_distortion: Distortion,
    /// Distances between S_m and M, relative to M's bounding-box diagonal.
    pub distances: Option<Distances>,
    pub angles: AngleStats,
    /// Interior edges of S_m whose faces' normals meet at dot < -0.5.
    pub folded_edges: usize,
    /// How much of M is a tube thinner than a base patch ([`metrics::thickness`]); absent
    /// with `skip_metrics`.
    pub thin_parts: Option<ThinReport>,
    /// How many base patches of S_m are strips, and how many of its faces with an angle
    /// under 5° they hold ([`metrics::patches`]); absent with `skip_metrics`.
    pub patch_shapes: Option<StripReport>,
    pub backend: String,
    pub per_level: Vec<LevelStats>,
    pub seconds: Timings,
    pub notes: Vec<String>,
}

impl Summary {
    /// What the written result met of the goals.
    pub fn goals(&self) -> FinestGoals {
        FinestGoals {
            distances: self.distances,
            angles: self.angles,
            folded_edges: self.folded_edges,
            patch_area_cv: self.patch_area_cv,
        }
    }
}

/// The goals of the issue as measured on a finest level: the fidelity goals (Hausdorff
/// distance, RMS distance, patch-area CV) and the shape goals (1st-percentile angle, no angle
/// under 5°, no folded edge).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FinestGoals {
    pub distances: Option<Distances>,
    pub angles: AngleStats,
    pub folded_edges: usize,
    pub patch_area_cv: f64,
}

impl FinestGoals {
    /// The number of fidelity goals.
    pub const FIDELITY: u32 = 3;

    fn measure(finest: &TriMesh, base_faces: usize, distances: Option<Distances>) -> Self {
        FinestGoals {
            distances,
            angles: metrics::angle_stats(finest),
            folded_edges: metrics::folded_edges(finest, -0.5),
            patch_area_cv: patch_area_cv(finest, base_faces),
        }
    }

    fn hausdorff(&self) -> f64 {
        self.distances
            .as_ref()
            .map_or(f64::INFINITY, |d| d.hausdorff)
    }

    fn rms(&self) -> f64 {
        self.distances.as_ref().map_or(f64::INFINITY, |d| d.rms)
    }

    /// Fidelity goals met: Hausdorff ≤ [`HAUSDORFF_GOAL`], RMS ≤ [`RMS_GOAL`], patch-area CV
    /// ≤ [`PATCH_CV_GOAL`].
    pub fn fidelity_met(&self) -> u32 {
        u32::from(self.hausdorff() <= HAUSDORFF_GOAL)
            + u32::from(self.rms() <= RMS_GOAL)
            + u32::from(self.patch_area_cv <= PATCH_CV_GOAL)
    }

    /// Shape goals met: 1st-percentile angle ≥ [`SHAPE_GOAL_DEG`], no angle under 5°, no
    /// folded edge.
    pub fn shape_met(&self) -> u32 {
        u32::from(self.angles.p1_deg >= SHAPE_GOAL_DEG)
            + u32::from(self.angles.below_5deg == 0)
            + u32::from(self.folded_edges == 0)
    }

    /// More fidelity goals, then more shape goals, then the smaller Hausdorff distance.
    pub fn better_than(&self, other: &FinestGoals) -> bool {
        (self.fidelity_met().cmp(&other.fidelity_met()))
            .then(self.shape_met().cmp(&other.shape_met()))
            .then(other.hausdorff().total_cmp(&self.hausdorff()))
            .is_gt()
    }

    /// The fidelity goals missed, in words.
    fn misses(&self) -> String {
        let mut out = Vec::new();
        if self.hausdorff() > HAUSDORFF_GOAL {
            out.push(format!(
                "the Hausdorff goal ({:.2}%)",
                self.hausdorff() * 100.0
            ));
        }
        if self.rms() > RMS_GOAL {
            out.push(format!("the RMS goal ({:.3}%)", self.rms() * 100.0));
        }
        if self.patch_area_cv > PATCH_CV_GOAL {
            out.push(format!(
                "the patch-area goal (CV {:.2})",
                self.patch_area_cv
            ));
        }
        out.join(" and ")
    }

    fn misses_or_none(&self) -> String {
        match self.misses() {
            m if m.is_empty() => format!(
                "meets every fidelity goal (Hausdorff {:.2}%)",
                self.hausdorff() * 100.0
            ),
            m => format!("misses {m}"),
        }
    }
}

/// Why a base was finished to the finest level ([`Summary::second_opinions`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FinishedRole {
    /// The base choice's winner.
    Chosen,
    /// The base choice's runner-up ([`BaseChoice::runner_up`]).
    RunnerUp,
    /// A sampled base of [`LARGER_SAMPLED_FACES`] faces, where the sampled candidate was
    /// smaller (no `--base-faces`, `--base auto`).
    LargerSampled,
    /// The best base so far, finished again with patch balancing in the sphere domain
    /// ([`PATCH_BALANCE`], `WrapOptions::patch_balance`).
    Balanced,
    /// The best base so far as it was built, where the base choice had flipped it
    /// ([`base::intrinsic_flips`]): the flips are chosen by the angles at the probe level,
    /// and they can cost distance on the finest.
    Unflipped,
    /// The best base so far, finished again with the points along M's long edges under the
    /// coverage bound as well (`WrapOptions::cover_edges`), where the Hausdorff goal is still
    /// missed and M has edges longer than the finest level's.
    Covered,
}

impl FinishedRole {
    fn describe(self) -> &'static str {
        match self {
            FinishedRole::Chosen => "the chosen base",
            FinishedRole::RunnerUp => "the runner-up base",
            FinishedRole::LargerSampled => "a larger base",
            FinishedRole::Balanced => "the best base so far, balanced",
            FinishedRole::Unflipped => "the best base so far without its flips",
            FinishedRole::Covered => "the best base so far, with M's long edges covered",
        }
    }
}

/// A base finished to the finest level, and what its result met.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct FinishedBase {
    pub role: FinishedRole,
    pub strategy: BaseStrategy,
    pub base_faces: usize,
    pub pinned: bool,
    pub flips: usize,
    pub goals: FinestGoals,
    /// This result is the one written: it is better than every other by
    /// [`FinestGoals::better_than`] (the first of equals).
    pub kept: bool,
}

/// One line for the notes: what the chosen base missed, what was finished after it, and
/// which was kept.
fn describe_second_opinions(finished: &[FinishedBase]) -> String {
    let one = |f: &FinishedBase| {
        format!(
            "{} ({} faces, {}) {}{}",
            f.role.describe(),
            f.base_faces,
            f.strategy.built(),
            f.goals.misses_or_none(),
            if f.kept { " — kept" } else { "" }
        )
    };
    let all: Vec<String> = finished.iter().map(one).collect();
    format!(
        "second opinions, since the chosen base missed a fidelity goal: {}",
        all.join("; ")
    )
}

/// The result of a run.
pub struct Remeshed {
    /// The validated (possibly repaired) input M; renumbered with `Options::canonical_order`.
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
    let (mut mesh, mut notes) = validate::validate(mesh)?;
    if opts.canonical_order {
        mesh = canonical_order(&mesh);
        notes
            .push("renumbered the input's vertices and faces by position (canonical order)".into());
    }
    let shift = recentre(&mut mesh);
    let scale = rescale(&mut mesh);
    // The pipeline works on M split flat where M is coarse; the metrics measure M itself
    // (the same surface).
    let (mut work, mut refined) = refine_flat(&mesh, working_faces(opts.wrap.levels));
    timings.validate = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress("sphere parameterization", 0, 1);
    let mut map = sphere::parameterize(&work)?;
    // M's faces long on the sphere (slivers across a CAD part's caps and sides) are split
    // further, and M mapped again.
    let mut extent = sphere_extent(&work, &map.points);
    let mut spanned = None;
    while extent > MAX_SPHERE_EXTENT
        && refined < MAX_FLAT_SPLITS
        && work.faces.len() < MAX_EXTENT_SPLIT_FACES
        && map.flips == 0
    {
        spanned.get_or_insert(extent);
        work = crate::shapes::split_1_to_4(&work);
        refined += 1;
        map = sphere::parameterize(&work)?;
        extent = sphere_extent(&work, &map.points);
    }
    if refined > 0 {
        let why = match spanned {
            Some(e) => format!(
                "; its faces were long on the sphere (90th percentile {:.1} times a 128-face base's edge)",
                e / BASE_EDGE_ON_SPHERE
            ),
            None => String::new(),
        };
        notes.push(format!(
            "the input's {} faces were split flat 1-to-4 {} (its surface unchanged) to {} faces before the sphere map{why}",
            mesh.faces.len(),
            match refined {
                1 => "once".to_string(),
                2 => "twice".to_string(),
                n => format!("{n} times"),
            },
            work.faces.len()
        ));
    }
    if map.flips > 0 {
        return Err(Error::Parameterization(format!(
            "{} flipped triangles on the sphere",
            map.flips
        )));
    }
    timings.parameterize = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress("base mesh", 0, 1);
    let mut surfaces = Surfaces::new(&work, &map.points);
    let candidates = base_candidates(&work, &map.points, &opts.base, &|pts| {
        surfaces.evaluate(kernels, pts)
    });
    let sampled = candidates.iter().any(|c| c.0 == BaseStrategy::Sample);
    if opts.base.strategy != BaseStrategy::Grow && !sampled {
        notes.push(
            "no sampled base could be built (too few vertices, or their sphere points do not surround the centre); the grown base was used"
                .to_string(),
        );
    }
    timings.base_mesh = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let BaseChoice {
        mut wrapping,
        mut base,
        strategy: mut base_strategy,
        candidates: base_candidates,
        repair_probe,
        mut runner_up,
        as_built: mut base_as_built,
    } = choose_base(&work, kernels, &surfaces, candidates, &opts.wrap, progress)?;
    timings.base_choice = t.elapsed().as_secs_f64();
    crate::memory::check(
        input_faces,
        base.faces.len(),
        opts.wrap.levels,
        opts.memory_limit,
    )?;
    let mut base_pinned = wrapping.opts.pin_base;
    let mut repair_every_level = wrapping.opts.repair_every_level;
    let mut patch_balance = wrapping.opts.patch_balance;
    let mut cover_edges = wrapping.opts.cover_edges;
    let snap = wrapping.opts.snaps();
    let mut base_flips = base_candidates
        .iter()
        .find(|c| c.chosen)
        .map_or(0, |c| c.flips);

    let t = Instant::now();
    wrapping.advance_to(wrapping.opts.levels, progress);
    let mut hierarchy = wrapping.finish();
    timings.shrink_wrap = t.elapsed().as_secs_f64();

    let t = Instant::now();
    progress("metrics", 0, 1);
    // In M's own units: undo `rescale` on the diagonal (the distances are relative to it).
    let measure = |hierarchy: &Hierarchy, base_faces: usize| {
        let finest = hierarchy.levels.last().expect("level 0 exists");
        let distances = (!opts.skip_metrics).then(|| {
            let mut d = metrics::surface_distances(&mesh, finest);
            d.diagonal /= scale;
            d
        });
        FinestGoals::measure(finest, base_faces, distances)
    };
    let mut goals = measure(&hierarchy, base.faces.len());
    timings.metrics = t.elapsed().as_secs_f64();

    // A result that misses a fidelity goal gets second opinions: the base choice's runner-up,
    // then a larger sampled base, then the best of these balanced, then the best so far as
    // built (without the choice's intrinsic flips), then the best so far with M's long edges
    // covered (while the Hausdorff goal is missed), each finished while a goal is still
    // missed; the result meeting the most goals is kept.
    let mut second_opinions = Vec::new();
    if !opts.skip_second_opinions
        && goals.distances.is_some()
        && goals.fidelity_met() < FinestGoals::FIDELITY
    {
        let t = Instant::now();
        let mut finished = vec![FinishedBase {
            role: FinishedRole::Chosen,
            strategy: base_strategy,
            base_faces: base.faces.len(),
            pinned: base_pinned,
            flips: base_flips,
            goals,
            kept: true,
        }];
        let largest_sampled = base_candidates
            .iter()
            .filter(|c| c.strategy == BaseStrategy::Sample)
            .map(|c| c.base_faces)
            .max();
        for role in [
            FinishedRole::RunnerUp,
            FinishedRole::LargerSampled,
            FinishedRole::Balanced,
            FinishedRole::Unflipped,
            FinishedRole::Covered,
        ] {
            if goals.fidelity_met() == FinestGoals::FIDELITY {
                break;
            }
            // The best base so far, to be finished again another way.
            let best_so_far = |as_built| OtherBase {
                base: base.clone(),
                strategy: base_strategy,
                pinned: base_pinned,
                flips: base_flips,
                as_built,
            };
            let other = match role {
                FinishedRole::RunnerUp => runner_up.take(),
                FinishedRole::Balanced => Some(best_so_far(base_as_built.clone())),
                FinishedRole::Covered if goals.hausdorff() > HAUSDORFF_GOAL => {
                    // Points along M's edges longer than the finest level's edges would be
                    // on the largest default base; none where M is finer than that.
                    let finest = (LARGER_SAMPLED_FACES as f64) * 4f64.powi(opts.wrap.levels as i32);
                    surfaces
                        .cover_edges((4.0 * work.area() / (3f64.sqrt() * finest)).sqrt() as f32);
                    (surfaces.cover.len() > surfaces.surface.len()).then(|| best_so_far(None))
                }
                FinishedRole::Covered => None,
                FinishedRole::Unflipped => base_as_built.take().map(|b| OtherBase {
                    base: b,
                    strategy: base_strategy,
                    pinned: base_pinned,
                    flips: 0,
                    as_built: None,
                }),
                _ if opts.base.strategy == BaseStrategy::Auto
                    && opts.base.target_faces.is_none()
                    && largest_sampled.is_some_and(|f| f < LARGER_SAMPLED_FACES) =>
                {
                    base::build_sampled(&work, &map.points, LARGER_SAMPLED_FACES, &opts.base).map(
                        |b| OtherBase {
                            base: b,
                            strategy: BaseStrategy::Sample,
                            pinned: false,
                            flips: 0,
                            as_built: None,
                        },
                    )
                }
                _ => None,
            };
            let Some(other) = other else { continue };
            if crate::memory::check(
                input_faces,
                base.faces.len() + other.base.faces.len(),
                opts.wrap.levels,
                opts.memory_limit,
            )
            .is_err()
            {
                notes.push(format!(
                    "not memory enough to finish {} ({} faces) beside the result",
                    role.describe(),
                    other.base.faces.len()
                ));
                break;
            }
            let mut wrap_opts = WrapOptions {
                pin_base: other.pinned,
                ..opts.wrap.clone()
            };
            if role == FinishedRole::Balanced {
                wrap_opts.repair_every_level = repair_every_level;
                wrap_opts.patch_balance = PATCH_BALANCE;
            }
            if role == FinishedRole::Covered {
                wrap_opts.repair_every_level = repair_every_level;
                wrap_opts.patch_balance = patch_balance;
                wrap_opts.cover_edges = true;
            }
            // The result in hand stands whatever happens to a second opinion.
            let mut w = match Wrapping::new(kernels, &surfaces, &other.base, &wrap_opts) {
                Ok(w) => w,
                Err(e) => {
                    notes.push(format!(
                        "{} ({} faces) was not finished: {e}",
                        role.describe(),
                        other.base.faces.len()
                    ));
                    continue;
                }
            };
            let stage = format!("shrink wrap ({})", role.describe());
            w.advance_to(wrap_opts.levels, &|_, done, total| {
                progress(&stage, done, total)
            });
            let (pinned, every_level, balance, covered) = (
                w.opts.pin_base,
                w.opts.repair_every_level,
                w.opts.patch_balance,
                w.opts.cover_edges,
            );
            let other_hierarchy = w.finish();
            progress("metrics", 0, 1);
            let other_goals = measure(&other_hierarchy, other.base.faces.len());
            let kept = other_goals.better_than(&goals);
            finished.push(FinishedBase {
                role,
                strategy: other.strategy,
                base_faces: other.base.faces.len(),
                pinned,
                flips: other.flips,
                goals: other_goals,
                kept,
            });
            if kept {
                finished
                    .iter_mut()
                    .rev()
                    .skip(1)
                    .for_each(|f| f.kept = false);
                hierarchy = other_hierarchy;
                base = other.base;
                base_as_built = other.as_built;
                base_strategy = other.strategy;
                base_pinned = pinned;
                base_flips = other.flips;
                repair_every_level = every_level;
                patch_balance = balance;
                cover_edges = covered;
                goals = other_goals;
            }
        }
        if finished.len() > 1 {
            notes.push(describe_second_opinions(&finished));
            second_opinions = finished;
            timings.second_opinions = t.elapsed().as_secs_f64();
        }
    }
    if let Some((faces, cv)) = base.flipped {
        notes.push(format!(
            "the base was grown without Delaunay flips: grown with them, its cells stayed unequal up to {faces} faces (area CV {cv:.2}); without them they are equal at {} faces (CV {:.2})",
            base.faces.len(),
            base.cell_area_cv
        ));
    }
    let t = Instant::now();
    // Measured on M itself: a flat split leaves the surface as it is but not the curvature
    // estimated at its vertices.
    let thin_parts = (!opts.skip_metrics).then(|| {
        let parts = if refined > 0 {
            let surface = crate::kernels::vec4s(&mesh.positions);
            ThinParts::measure(
                &mesh,
                &crate::kernels::bvh::MeshBvh::new(surface, &mesh.faces),
            )
        } else {
            ThinParts::measure(&work, &surfaces.surface_bvh)
        };
        parts.report(base.faces.len())
    });
    if let Some(hint) = thin_parts.and_then(|t| t.hint(base.faces.len())) {
        notes.push(hint);
    }
    let FinestGoals {
        distances,
        angles,
        folded_edges,
        patch_area_cv,
    } = goals;
    let finest = hierarchy.levels.last().expect("level 0 exists");
    let patch_shapes =
        (!opts.skip_metrics).then(|| metrics::strip_report(finest, base.faces.len()));
    if let Some(note) = patch_shapes.and_then(|p| p.note()) {
        notes.push(note);
    }
    timings.metrics += t.elapsed().as_secs_f64();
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
        input_refined: refined,
        output_vertices: finest.positions.len(),
        output_faces: finest.faces.len(),
        levels: opts.wrap.levels,
        base_faces: base.faces.len(),
        base_strategy,
        base_candidates,
        base_pinned,
        base_flips,
        canonical_order: opts.canonical_order,
        snap,
        repair_every_level,
        patch_balance,
        cover_edges,
        repair_probe,
        second_opinions,
        base_splits: base.splits,
        base_cell_area_cv: base.cell_area_cv,
        base_flipped_cv: base.flipped.map(|(_, cv)| cv),
        patch_area_cv,
        sphere_flips: map.flips,
        sphere_distortion: map.distortion,
        distances,
        angles,
        folded_edges,
        thin_parts,
        patch_shapes,
        backend: kernels.name(),
        per_level: hierarchy.stats.clone(),
        seconds: timings,
        notes,
    };
    if shift != glam::DVec3::ZERO || scale != 1.0 {
        for level in hierarchy
            .levels
            .iter_mut()
            .chain(std::iter::once(&mut mesh))
        {
            level
                .positions
                .iter_mut()
                .for_each(|p| *p = *p / scale + shift);
        }
    }
    Ok(Remeshed {
        input: mesh,
        hierarchy,
        summary,
    })
}

/// An input with fewer faces than this is split flat 1-to-4 (new vertices at the edge
/// midpoints, so its surface is unchanged) until it has at least this many, before the
/// sphere map (our addition), and from level 4 on until it has [`working_faces`]. The
/// sphere map is linear on each face of M and F evaluates it there, so where a face of M is
/// as large as a patch of S the map cannot bend inside the patch, and M's vertices are all
/// the snap can aim at. Measured at level 5 on three control
/// meshes (odedstein/meshes; 220, 268 and 372 faces), Hausdorff without → 1,000 → 2,000 →
/// 16,000: fish's 1.35% → 1.02% → 1.02% → 0.59%, penguin's 1.78% → 1.51% → 1.96% → 1.08%,
/// spot's 1.40% → 0.96% → 0.78% → 0.71%, and the patch-area CV of penguin's 0.71 → 0.30 →
/// 0.22 → 0.23; the 48-face cube 0.82% → 0.41% at 1,000.
pub const MIN_WORKING_FACES: usize = 1_000;

/// The faces M is split flat to before a run of `levels` levels: [`MIN_WORKING_FACES`], and
/// 4^(levels+1), so that a face of M carries at most about 32 faces of S_levels on the
/// largest default base (128 faces), whatever the level. Measured at level 5 (4,096 faces)
/// on decimated-knight.off (1,000 faces, split twice): faces under 5° 545 → 3, folded edges
/// 30 → 12, 1st-percentile angle 7.2° → 11.4°, Hausdorff 0.65% → 0.53%. A larger bound helps
/// further but costs time where M is split: 16,000 faces split spot.obj (5,856) once and
/// doubled its time.
pub fn working_faces(levels: u32) -> usize {
    MIN_WORKING_FACES.max(4usize.saturating_pow(levels.saturating_add(1)))
}

/// How long on the sphere M's faces may be before M is split flat once more (our
/// addition): the 90th percentile over M's area of the longest chord of each face's sphere
/// triangle ([`sphere_extent`]) may be at most twice the edge of an equilateral triangle
/// of a 128-face base's area (2 × [`BASE_EDGE_ON_SPHERE`]). Where M's faces are longer, a face of M spans
/// more than a base patch and the map cannot bend inside it. Measured, in units of that
/// edge, after the split to [`working_faces`] at level 5: at most 0.40 on the files of
/// `../shared/meshes` (spot; decimated-knight.off 0.35 split twice), 0.88 on the stress
/// shapes (the coil) and 0.90 on the outside meshes (penguin's cage); 3.2–3.7 on CAD
/// cylinders whose caps are fanned from a rim vertex (`shapes::cad_cylinder`, 1,030 and
/// 2,048 segments) and 3.2 on a CAD cube whose top alone is finely tessellated, which broke:
/// 2,048 segments (8,188 faces) gave a Hausdorff distance of 23% and a patch-area CV of 4.7,
/// 1,030 segments 6.7% and 1.6, the cube 1.37% and 2.0. Split until under the bound (once
/// or twice), such cylinders of 64 to 2,048 segments and heights 0.5 to 10, and the cube,
/// meet every fidelity goal. Counted over faces instead of area, the percentile missed the
/// cube (most of its faces are in the top).
pub const MAX_SPHERE_EXTENT: f64 = 2.0 * BASE_EDGE_ON_SPHERE;

/// The edge of an equilateral triangle of a 128-face base's area on the unit sphere,
/// √(4 · 4π/128 / √3), the unit of [`MAX_SPHERE_EXTENT`].
pub const BASE_EDGE_ON_SPHERE: f64 = 0.476_156_403_431_978_7;

/// At most this many flat splits in all; an input still longer on the sphere is wrapped as
/// it is.
pub const MAX_FLAT_SPLITS: u32 = 6;

/// A mesh of this many faces or more is not split for its length on the sphere (it would
/// pass a million faces); it is wrapped as it is.
pub const MAX_EXTENT_SPLIT_FACES: usize = 262_144;

/// The 90th percentile over M's area of the longest chord of each face's triangle on the
/// sphere: the length on the sphere that faces holding 90% of M's area stay within.
pub fn sphere_extent(mesh: &TriMesh, sphere: &[glam::DVec3]) -> f64 {
    let area = mesh.face_areas();
    let mut longest: Vec<(f64, f64)> = mesh
        .faces
        .iter()
        .zip(&area)
        .map(|(f, &a)| {
            let [p, q, r] = f.map(|v| sphere[v as usize]);
            (p.distance(q).max(q.distance(r)).max(r.distance(p)), a)
        })
        .collect();
    longest.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    let total: f64 = area.iter().sum();
    let mut held = 0.0;
    for &(chord, a) in &longest {
        held += a;
        if held >= 0.9 * total {
            return chord;
        }
    }
    longest.last().map_or(0.0, |x| x.0)
}

/// `mesh` split flat 1-to-4 until it has `min_faces` faces, and how many times.
fn refine_flat(mesh: &TriMesh, min_faces: usize) -> (TriMesh, u32) {
    let mut work = mesh.clone();
    let mut times = 0;
    while work.faces.len() < min_faces {
        work = crate::shapes::split_1_to_4(&work);
        times += 1;
    }
    (work, times)
}

/// M renumbered in an order that depends on its geometry only: vertices in lexicographic
/// order of their positions (x, then y, then z; equal positions by their old order), faces
/// with their smallest vertex first (orientation kept), in lexicographic order of their
/// corners.
pub fn canonical_order(mesh: &TriMesh) -> TriMesh {
    let n = mesh.positions.len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_by(|&a, &b| {
        let (p, q) = (mesh.positions[a as usize], mesh.positions[b as usize]);
        p.x.total_cmp(&q.x)
            .then(p.y.total_cmp(&q.y))
            .then(p.z.total_cmp(&q.z))
            .then(a.cmp(&b))
    });
    let mut new_index = vec![0u32; n];
    for (i, &v) in order.iter().enumerate() {
        new_index[v as usize] = i as u32;
    }
    let positions = order.iter().map(|&v| mesh.positions[v as usize]).collect();
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| {
            let g = f.map(|v| new_index[v as usize]);
            let k = (0..3).min_by_key(|&k| g[k]).unwrap_or(0);
            [g[k], g[(k + 1) % 3], g[(k + 2) % 3]]
        })
        .collect();
    faces.sort_unstable();
    TriMesh::new(positions, faces)
}

/// Move M's bounding-box centre to the origin when it lies farther from it than the diagonal,
/// and return the shift that undoes it (zero when M is left as it is). The kernels work in
/// f32, whose spacing near a coordinate x is about 6e-8·|x|: far from the origin that is a
/// large part of M's own size (measured, a unit sphere at (1e5, -2e5, 3e5), level 4:
/// Hausdorff 1.45% and RMS 0.19% of the diagonal against 0.11% and 0.027% at the origin).
/// Within one diagonal the loss stays under 1e-7 of the diagonal, and such meshes are left
/// as they are, bit for bit.
pub fn recentre(mesh: &mut TriMesh) -> glam::DVec3 {
    let (lo, hi) = mesh.bounds();
    let centre = 0.5 * (lo + hi);
    if centre.length() <= (hi - lo).length() {
        return glam::DVec3::ZERO;
    }
    mesh.positions.iter_mut().for_each(|p| *p -= centre);
    centre
}

/// Scale M (already centred by [`recentre`]) by a power of two to a bounding-box diagonal
/// near 1 when its diagonal is outside [1/64, 64], and return the factor (1 when M is left as
/// it is). The kernels work in f32 with a few absolute floors (a smallest edge length, a
/// smallest determinant), and their energies take lengths to the fourth power, which
/// overflow f32 above about 1e9 and lose precision below about 1e-9: spot.obj scaled by
/// 1e12 went to Hausdorff 1.59% and a 1st-percentile angle of 0.3° at level 4 (0.33% and
/// 25.2° as it is), scaled by 1e-9 to 0.84%. A power of two scales every coordinate exactly,
/// in f64 and in f32, so the result is the one at the scaled size, exactly scaled back.
pub fn rescale(mesh: &mut TriMesh) -> f64 {
    let (lo, hi) = mesh.bounds();
    let diagonal = (hi - lo).length();
    if !diagonal.is_normal() || (1.0 / 64.0..=64.0).contains(&diagonal) {
        return 1.0;
    }
    let scale = 2f64.powi(-diagonal.log2().round() as i32);
    mesh.positions.iter_mut().for_each(|p| *p *= scale);
    scale
}

/// One candidate base mesh, as measured at the probe level.
#[derive(Clone, Debug, Serialize)]
pub struct BaseCandidate {
    pub strategy: BaseStrategy,
    pub base_faces: usize,
    /// S0's vertices kept where the base stage put them (`WrapOptions::pin_base`).
    pub pinned: bool,
    /// Intrinsic Delaunay flips applied to the built base after a first probe
    /// ([`base::intrinsic_flips`]); 0 when the base is as built.
    pub flips: usize,
    pub probe_level: u32,
    /// 1st-percentile minimum angle at the probe level, degrees.
    pub p1_deg: f64,
    /// Share of the probe level's faces with an angle under 5°, plus folded edges per face.
    pub bad_share: f64,
    /// Two-sided Hausdorff distance at the probe level, relative to M's diagonal (the quick
    /// vertex estimate, [`metrics::vertex_hausdorff`]).
    pub hausdorff: f64,
    /// The Hausdorff distance the goal is judged on ([`predict_hausdorff`]: `hausdorff` halved
    /// once per level from the probe level to the finest).
    pub hausdorff_predicted: f64,
    /// Coefficient of variation of the base-patch areas at the probe level.
    pub patch_cv: f64,
    /// `p1_deg - 100 * bad_share`: the shape score the choice maximises.
    pub shape_score: f64,
    /// How many of the two fidelity goals the probe meets: predicted Hausdorff distance at
    /// most [`HAUSDORFF_GOAL`], patch-area CV at most [`PATCH_CV_GOAL`].
    pub goals_met: u32,
    /// Within [`HAUSDORFF_SLACK`] of the grown base's distance (the grown base always is).
    pub eligible: bool,
    /// Among the candidates: the base chosen. For `Summary::repair_probe`: its run (with the
    /// repair after every level) is the one that went on to the finest level.
    pub chosen: bool,
}

/// The Hausdorff distance to judge the goal on for a probe `more` levels above the finest,
/// at distance `h`: half of it per level. Where S follows M, a level halves its edges and so
/// at least halves its distance to M (the chord error goes with the edge length at a sharp
/// edge or corner of M, with its square on a smooth part). A run that converges more slowly
/// (a thin part cut off) is caught at the finest level, where a missed goal gets second
/// opinions. What it changed is measured at [`choose_base`].
pub fn predict_hausdorff(h: f64, more: u32) -> f64 {
    h * 0.5f64.powi(more as i32)
}

/// A candidate base may be at most this factor farther from M (Hausdorff at the probe level)
/// than the paper's grown base to be chosen.
pub const HAUSDORFF_SLACK: f64 = 1.1;

/// The Hausdorff distance (relative to M's diagonal) a result should stay within.
pub const HAUSDORFF_GOAL: f64 = 0.01;

/// The 1st-percentile minimum angle (degrees) a result should reach.
pub const SHAPE_GOAL_DEG: f64 = 20.0;

/// The size of the sampled base finished when the chosen base and the runner-up both miss a
/// fidelity goal and the sampled candidate was smaller (the grown base's upper limit; knight
/// and scorpion choose bases of this size in the files' poses).
pub const LARGER_SAMPLED_FACES: usize = 128;

/// γ of `WrapOptions::patch_balance` for the second opinion [`FinishedRole::Balanced`].
/// Measured at level 5 on scorpion in a random pose (its chosen base, without second
/// opinions): patch-area CV 0.374 with none, 0.302 with γ = 0.5, 0.293 with 1.
pub const PATCH_BALANCE: f32 = 1.0;

/// The RMS distance (relative to M's diagonal) a result should stay within.
pub const RMS_GOAL: f64 = 0.001;

/// The coefficient of variation of the base-patch areas a result should stay within.
pub const PATCH_CV_GOAL: f64 = 0.35;

/// The probe level for a run to `levels`: one below the finest, at most 4 (the level-5
/// ranking of the candidates on the test meshes matched the level-4 one, and not always the
/// level-3 one).
pub fn probe_level(levels: u32) -> u32 {
    levels.saturating_sub(1).min(4)
}

/// The base meshes to consider under `opts.strategy`, grown one first where there is one.
pub fn base_candidates(
    mesh: &TriMesh,
    sphere: &[glam::DVec3],
    opts: &BaseOptions,
    eval: &dyn Fn(&[glam::DVec3]) -> Vec<glam::DVec3>,
) -> Vec<(BaseStrategy, BaseMesh)> {
    let sampled = |faces: usize| {
        base::build_sampled(mesh, sphere, faces, opts).map(|b| (BaseStrategy::Sample, b))
    };
    match opts.strategy {
        BaseStrategy::Grow => vec![(BaseStrategy::Grow, base::build(mesh, sphere, opts, eval))],
        BaseStrategy::Sample => {
            let faces = opts.target_faces.unwrap_or(base::SAMPLED_FACES);
            // Fall back to the grown base if the samples do not triangulate.
            sampled(faces).map(|c| vec![c]).unwrap_or_else(|| {
                vec![(BaseStrategy::Grow, base::build(mesh, sphere, opts, eval))]
            })
        }
        BaseStrategy::Auto => {
            let grown = base::build(mesh, sphere, opts, eval);
            // A grown base whose growth with flips ran to the face limit (and was grown again
            // without them) gives the sampled base that limit's size: those are the shapes
            // (knight, scorpion) where the larger sampled base won.
            let n = grown.flipped.map_or(grown.faces.len(), |(faces, _)| faces);
            let mut out = vec![(BaseStrategy::Grow, grown)];
            // A sampled base of the grown one's size when that is a given target or at least
            // SAMPLED_FACES, else of SAMPLED_FACES (on the test meshes a small sampled base
            // never won: too few vertices to follow the protrusions).
            out.extend(sampled(match opts.target_faces {
                Some(t) => t,
                None => n.max(base::SAMPLED_FACES),
            }));
            out
        }
    }
}

/// What [`choose_base`] decided, with the winner's loop at its probe level.
pub struct BaseChoice<'a> {
    pub wrapping: Wrapping<'a>,
    pub base: BaseMesh,
    pub strategy: BaseStrategy,
    /// Every candidate as measured (empty when there was no choice).
    pub candidates: Vec<BaseCandidate>,
    /// The winner probed with the repair after every level (see `Summary::repair_probe`).
    pub repair_probe: Option<BaseCandidate>,
    /// The best of the other candidates, finished as well when the winner misses a fidelity
    /// goal on the finest level ([`Summary::second_opinions`]).
    pub runner_up: Option<OtherBase>,
    /// The winner's base before its intrinsic flips, where it has some.
    pub as_built: Option<BaseMesh>,
}

/// A base to finish besides the chosen one ([`Summary::second_opinions`]): the candidate
/// ranked second by [`choose_base`] (a different base from the winner's, as probed, with its
/// intrinsic flips, pinned or not), or a larger sampled base.
#[derive(Clone, Debug)]
pub struct OtherBase {
    pub base: BaseMesh,
    pub strategy: BaseStrategy,
    pub pinned: bool,
    pub flips: usize,
    /// The base before its intrinsic flips, where it has some.
    pub as_built: Option<BaseMesh>,
}

/// Shrink-wrap every candidate base to the probe level and keep the best among those whose
/// Hausdorff distance is within [`HAUSDORFF_SLACK`] of the first (grown) candidate's: the one
/// that meets more of the fidelity goals (`goals_met`), then the highest `shape_score`. The
/// winner's loop goes on from where the probe stopped.
///
/// The Hausdorff goal is judged on the distance predicted for the finest level
/// ([`predict_hausdorff`]: half the probe level's per level), not on the probe level's own,
/// which refused bases only because they were still coarse there. Measured at level 5 against
/// the probe level's own distance: CAD cylinders ([`crate::shapes::cad_cylinder`], 64 and 256
/// segments, heights 1, 2, 3 and 5) at heights 2 and 3 took a 72-face sampled base (Hausdorff
/// 0.49–0.96%, 1st-percentile angle 6.3–14.6°) and now take the grown 20-face one (0.46–0.59%,
/// 39.6–45.1°); fandisk takes its grown 44-face base instead of the sampled one (Hausdorff
/// 0.32% → 0.41%, 1st-percentile angle 32.5° → 31.1°); armadillo's sampled base takes the 13
/// intrinsic flips it was refused (faces under 5° 478 → 546, Hausdorff 0.47% → 0.50%,
/// patch-area CV 0.28 → 0.31); the other six test meshes are byte-identical. At level 6 the
/// prediction is a quarter of the probe's distance, and armadillo takes its grown 24-face base
/// (0.71%, faces under 5° 2151 → 27, with 98,304 faces instead of 294,912).
///
/// Goals before shape: with shape alone, armadillo kept its grown base (level 5: Hausdorff
/// 1.28%, faces under 5° 143); the sampled one meets the distance goal at the probe level and
/// now wins (0.45%, 1325 faces under 5°). No choice on the test meshes meets the shape goals
/// there, and every other choice stayed the same. Horse keeps its grown
/// base: its sampled one fails the patch-area goal (CV 0.40) as the grown one fails the
/// distance goal at the probe level, and the grown one is better shaped.
///
/// A winner that misses the patch-area goal is probed once more with S0's vertices pinned
/// (`WrapOptions::pin_base`), and the pinned run wins if it is eligible, meets as many goals
/// and has the lower patch-area CV. Of the test meshes only scorpion needed it: level 5,
/// patch-area CV 0.39 → 0.33, Hausdorff 0.72% → 0.90%, faces under 5° 38075 → 39189. Since
/// the intrinsic flips below, scorpion's flipped base meets the patch-area goal unpinned.
///
/// Before the choice, a candidate whose probe misses the shape goal ([`SHAPE_GOAL_DEG`]) is
/// flipped towards an intrinsic Delaunay triangulation of its patches
/// ([`base::intrinsic_flips`]) and probed again; the flipped base replaces it if it meets as
/// many goals, has the higher shape score, and its patch-area CV stays within the goal or the
/// unflipped one's. Level 5: knight's sampled base (17 flips) 1st-percentile angle 5.8° →
/// 7.1°, faces under 5° 861 → 580, folded edges 114 → 27, Hausdorff 0.94% → 0.98%;
/// scorpion's grown base (66 flips) no longer needs pinning, and faces under 5° go 41610 →
/// 26694, folded edges 8016 → 3781, Hausdorff 0.91% → 0.98%. Horse's flipped base is refused
/// (patch-area CV 0.40 → 0.42); armadillo's was (Hausdorff at the probe level 0.83% → 1.14%,
/// over the goal) until the goal was judged on the predicted distance (above), and fandisk,
/// spot and igea meet the shape goal at the probe.
///
/// The probes repair the finest level only (`WrapOptions::repair_every_level` off): with the
/// repair after every level in the probes, knight's sampled base fell out of the Hausdorff
/// slack and its grown one won (level 5: Hausdorff 1.07%, patch-area CV 0.37). The winner is
/// then probed once more with the repair after every level, and that run goes on if it meets
/// as many goals; otherwise the winner's own probe goes on. On the test meshes only scorpion
/// keeps the repair on the finest level only: the repair moves patch boundaries, and its
/// patch-area CV at the probe level was 0.36 with it.
pub fn choose_base<'a>(
    mesh: &TriMesh,
    kernels: &'a dyn Kernels,
    surfaces: &'a Surfaces,
    candidates: Vec<(BaseStrategy, BaseMesh)>,
    opts: &WrapOptions,
    progress: Progress,
) -> Result<BaseChoice<'a>> {
    let probe = probe_level(opts.levels);
    if candidates.len() == 1 || probe == 0 {
        let (strategy, base) = candidates.into_iter().next().expect("one candidate");
        return Ok(BaseChoice {
            wrapping: Wrapping::new(kernels, surfaces, &base, opts)?,
            base,
            strategy,
            candidates: Vec::new(),
            repair_probe: None,
            runner_up: None,
            as_built: None,
        });
    }
    let reference = metrics::ClosestPoint::new(mesh);
    let measure = |strategy: BaseStrategy, base: &BaseMesh, opts: &WrapOptions| {
        let mut w = Wrapping::new(kernels, surfaces, base, opts)?;
        w.advance_to(probe, &|_, _, _| {});
        let level = w.finest();
        let angles = metrics::angle_stats(level);
        let folds = metrics::folded_edges(level, -0.5);
        let faces = level.faces.len().max(1) as f64;
        let bad_share = (angles.below_5deg + folds) as f64 / faces;
        let hausdorff = metrics::vertex_hausdorff(mesh, &reference, level);
        let hausdorff_predicted = predict_hausdorff(hausdorff, opts.levels - probe);
        let patch_cv = patch_area_cv(level, base.faces.len());
        let goals_met =
            u32::from(hausdorff_predicted <= HAUSDORFF_GOAL) + u32::from(patch_cv <= PATCH_CV_GOAL);
        let c = BaseCandidate {
            strategy,
            base_faces: base.faces.len(),
            pinned: w.opts.pin_base,
            flips: 0,
            probe_level: probe,
            p1_deg: angles.p1_deg,
            bad_share,
            hausdorff,
            hausdorff_predicted,
            patch_cv,
            shape_score: angles.p1_deg - 100.0 * bad_share,
            goals_met,
            eligible: true,
            chosen: false,
        };
        Ok::<_, Error>((c, w))
    };
    let count = candidates.len();
    let probe_opts = WrapOptions {
        repair_every_level: false,
        ..opts.clone()
    };
    // The candidates' probes are independent, so they run side by side (each is the same
    // deterministic run as alone, so the choice does not depend on the number of cores).
    progress("choosing the base mesh", 0, count);
    let probed = candidates
        .into_par_iter()
        .map(|(strategy, base)| {
            let (c, w) = measure(strategy, &base, &probe_opts)?;
            Ok((c, (w, base, strategy)))
        })
        .collect::<Result<Vec<_>>>()?;
    let (mut measured, mut runs): (Vec<_>, Vec<_>) = probed.into_iter().unzip();
    // Each run's base before its intrinsic flips, where it was flipped.
    let mut as_built: Vec<Option<BaseMesh>> = vec![None; count];
    // A candidate that misses the shape goal at the probe level is flipped towards an
    // intrinsic Delaunay triangulation of its patches and probed again; the flipped base takes
    // its place if it meets as many goals, is better shaped and keeps its patch areas within
    // the goal or the unflipped spread.
    let flipped_probes = (0..count)
        .into_par_iter()
        .map(|i| {
            if measured[i].p1_deg >= SHAPE_GOAL_DEG {
                return Ok(None);
            }
            let Some((flipped, flips)) =
                base::intrinsic_flips(&runs[i].1, runs[i].0.finest(), probe)
            else {
                return Ok(None);
            };
            let (c, w) = measure(runs[i].2, &flipped, &probe_opts)?;
            Ok(Some((c, w, flipped, flips)))
        })
        .collect::<Result<Vec<_>>>()?;
    for (i, probed) in flipped_probes.into_iter().enumerate() {
        let Some((mut c, w, flipped, flips)) = probed else {
            continue;
        };
        let old = &measured[i];
        if c.goals_met >= old.goals_met
            && c.shape_score > old.shape_score
            && c.patch_cv <= old.patch_cv.max(PATCH_CV_GOAL)
        {
            c.flips = flips;
            measured[i] = c;
            let strategy = runs[i].2;
            let (_, before, _) = std::mem::replace(&mut runs[i], (w, flipped, strategy));
            as_built[i] = Some(before);
        }
    }
    // Which candidate each run descends from (the pinned probe below is the winner's base).
    let mut origin: Vec<usize> = (0..count).collect();
    let bound = measured[0].hausdorff * HAUSDORFF_SLACK;
    for c in measured.iter_mut() {
        c.eligible = c.hausdorff <= bound;
    }
    measured[0].eligible = true;
    let rank = |a: &BaseCandidate, b: &BaseCandidate| {
        (a.eligible.cmp(&b.eligible))
            .then(a.goals_met.cmp(&b.goals_met))
            .then(a.shape_score.total_cmp(&b.shape_score))
    };
    let mut best = (0..measured.len())
        .filter(|&i| measured[i].eligible)
        .max_by(|&a, &b| rank(&measured[a], &measured[b]).then(b.cmp(&a)))
        .unwrap_or(0);
    // A winner that misses the patch-area goal is probed again with S0's vertices pinned
    // where the base put them (its equal-area layout), and the pinned run is kept when it is
    // eligible, meets as many goals and spreads the patch areas less.
    if measured[best].patch_cv > PATCH_CV_GOAL && !measured[best].pinned {
        progress("choosing the base mesh", count, count + 1);
        let pinned_opts = WrapOptions {
            pin_base: true,
            ..probe_opts.clone()
        };
        let (strategy, base) = (runs[best].2, runs[best].1.clone());
        let (mut c, w) = measure(strategy, &base, &pinned_opts)?;
        c.eligible = c.hausdorff <= bound;
        let better = c.eligible
            && c.goals_met >= measured[best].goals_met
            && c.patch_cv < measured[best].patch_cv;
        measured.push(c);
        runs.push((w, base, strategy));
        as_built.push(as_built[best].clone());
        origin.push(origin[best]);
        if better {
            best = measured.len() - 1;
        }
    }
    measured[best].chosen = true;
    // The runner-up: the best-ranked run of another base (eligible first).
    let runner_up = (0..measured.len())
        .filter(|&i| origin[i] != origin[best])
        .max_by(|&a, &b| rank(&measured[a], &measured[b]).then(b.cmp(&a)))
        .map(|i| OtherBase {
            base: runs[i].1.clone(),
            strategy: runs[i].2,
            pinned: measured[i].pinned,
            flips: measured[i].flips,
            as_built: as_built[i].clone(),
        });
    let (mut w, base, strategy) = runs.swap_remove(best);
    let as_built = as_built.swap_remove(best);
    drop(runs);
    // The probes ran with the repair on the finest level only. The winner is probed once
    // more with the repair after every level, which goes on if it meets as many goals: the
    // repair moves patch boundaries, and on scorpion it cost the patch-area goal.
    let mut repair_probe = None;
    if opts.repair_every_level {
        let every = WrapOptions {
            pin_base: w.opts.pin_base,
            ..opts.clone()
        };
        progress("choosing the base mesh", count + 1, count + 2);
        let (mut c, w2) = measure(strategy, &base, &every)?;
        c.flips = measured[best].flips;
        c.eligible = c.hausdorff <= bound;
        c.chosen = c.goals_met >= measured[best].goals_met;
        if c.chosen {
            w = w2;
        }
        repair_probe = Some(c);
    }
    Ok(BaseChoice {
        wrapping: w,
        base,
        strategy,
        candidates: measured,
        repair_probe,
        runner_up,
        as_built,
    })
}

/// Coefficient of variation of the areas of the base patches of a level (faces 4^k·i ..
/// 4^k·(i+1) descend from base face i).
pub fn patch_area_cv(level: &TriMesh, base_faces: usize) -> f64 {
    metrics::coefficient_of_variation(&metrics::patches::patch_areas(level, base_faces))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a unit icosahedron (faces of equal area) every face's longest chord is the edge,
    /// 4 / √(10 + 2√5); split flat once and pushed onto the sphere, the 90th percentile is
    /// a child's edge, shorter than the parent's but more than half of it. With one vertex
    /// of M pulled out (its five faces then hold most of M's area), the value is where the
    /// faces no longer than it first hold 90% of M's area.
    #[test]
    fn sphere_extent_is_the_90th_percentile_over_area_of_the_longest_chords() {
        let ico = crate::shapes::icosahedron();
        let on_sphere: Vec<glam::DVec3> = ico.positions.iter().map(|p| p.normalize()).collect();
        let edge = 4.0 / (10.0 + 2.0 * 5f64.sqrt()).sqrt();
        assert!((sphere_extent(&ico, &on_sphere) - edge).abs() < 1e-12);
        let fine = crate::shapes::split_1_to_4(&ico);
        let on_sphere: Vec<glam::DVec3> = fine.positions.iter().map(|p| p.normalize()).collect();
        let e = sphere_extent(&fine, &on_sphere);
        assert!(e > 0.5 * edge && e < edge, "{e} against {edge}");
        let mut pulled = fine.clone();
        pulled.positions[0] *= 20.0;
        let e = sphere_extent(&pulled, &on_sphere);
        let area = pulled.face_areas();
        let total: f64 = area.iter().sum();
        let chord = |f: &[u32; 3]| {
            let [p, q, r] = f.map(|v| on_sphere[v as usize]);
            p.distance(q).max(q.distance(r)).max(r.distance(p))
        };
        let share = |keep: &dyn Fn(f64) -> bool| {
            let held: f64 = (pulled.faces.iter().zip(&area))
                .filter(|(f, _)| keep(chord(f)))
                .map(|(_, a)| a)
                .sum();
            held / total
        };
        assert!(share(&|c| c <= e) >= 0.9);
        assert!(share(&|c| c < e) < 0.9);
        assert_eq!(
            sphere_extent(&TriMesh::new(Vec::new(), Vec::new()), &[]),
            0.0
        );
    }
}
