//! Typed errors of the library. Every message says what is wrong, where, and what to do.

use std::path::PathBuf;

/// Everything that can go wrong in shrinkwrap. The binary prints the message and exits non-zero.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    // ---- reading and writing -------------------------------------------------------------
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source} (check that the folder exists and is writable)")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path}: unsupported file extension; use .obj, .ply, .off or .stl (.obj or .ply for output)"
    )]
    UnsupportedFormat { path: PathBuf },
    #[error("{path}: {message} (the file is malformed or truncated; re-export it from its source)")]
    Parse { path: PathBuf, message: String },

    // ---- input validation (checked before any work) --------------------------------------
    #[error("the mesh is empty ({vertices} vertices, {faces} faces); give a closed triangle mesh")]
    EmptyMesh { vertices: usize, faces: usize },
    #[error(
        "vertex {vertex} has a non-finite coordinate ({value}); remove or fix NaN/infinite values"
    )]
    NonFiniteCoordinate { vertex: usize, value: f64 },
    #[error(
        "face {face} refers to vertex {index}, but the mesh has only {vertices} vertices; the file is corrupt"
    )]
    IndexOutOfRange {
        face: usize,
        index: u64,
        vertices: usize,
    },
    #[error(
        "the mesh is not closed: {} in {} (first at vertices {first_edge:?}); fill the holes (e.g. MeshLab 'Close Holes') and retry",
        counted(*boundary_edges, "boundary edge"),
        counted(*boundary_loops, "hole")
    )]
    NotClosed {
        boundary_edges: usize,
        boundary_loops: usize,
        first_edge: [u32; 2],
    },
    #[error(
        "{} (more than two faces share an edge; first at vertices {first_edge:?}); remove duplicate or fin faces and retry",
        counted(*count, "non-manifold edge")
    )]
    NonManifoldEdge { count: usize, first_edge: [u32; 2] },
    #[error(
        "{} (first: vertex {first_vertex}, whose faces form {fans} separate fans); split the vertex into one per fan and retry",
        counted(*count, "non-manifold (pinch) vertex")
    )]
    NonManifoldVertex {
        count: usize,
        first_vertex: usize,
        fans: usize,
    },
    #[error(
        "the mesh has {components} connected components (sizes in faces: {sizes:?}); remesh one closed surface at a time"
    )]
    MultipleComponents {
        components: usize,
        sizes: Vec<usize>,
    },
    #[error(
        "the mesh has genus {genus} (Euler characteristic {euler}); shrink wrapping needs genus 0 (a sphere-like surface without handles)"
    )]
    NotGenusZero { genus: i64, euler: i64 },
    #[error("the mesh is not orientable (a Moebius-like strip); it cannot be remeshed")]
    NotOrientable,
    #[error(
        "{} (first: face {first_face}); collapse or remove them (e.g. MeshLab 'Remove Zero Area Faces') and retry",
        counted(*count, "degenerate (zero-area) face")
    )]
    DegenerateFaces { count: usize, first_face: usize },

    // ---- pipeline --------------------------------------------------------------------------
    #[error("sphere parameterization failed: {0}")]
    Parameterization(String),
    #[error("invalid option: {0}")]
    InvalidOption(String),
    #[error(
        "--levels {levels} gives {faces} faces ({base_faces} base faces × 4^{levels}), which needs about {} of memory, {}; {}",
        gib(*needed),
        if *given {
            format!("over the --memory-limit of {}", gib(*limit))
        } else {
            format!("and {} is available", gib(*limit))
        },
        too_large_advice(*fits, *given)
    )]
    TooLarge {
        levels: u32,
        faces: u64,
        base_faces: usize,
        /// Estimated peak memory, bytes.
        needed: u64,
        /// The memory the run may use, bytes: given (`--memory-limit`) or available.
        limit: u64,
        given: bool,
        /// The most levels that fit, if any.
        fits: Option<u32>,
    },
    #[error(
        "no {wanted} adapter found (adapters seen: {found}); install a Vulkan driver (without a GPU: apt-get install mesa-vulkan-drivers libvulkan1 for lavapipe) or use --backend cpu"
    )]
    NoGpuAdapter { wanted: &'static str, found: String },
    #[error("cannot open a device on GPU adapter {adapter}: {message}; use --backend cpu")]
    GpuDevice { adapter: String, message: String },
    #[error("{stage} failed: {message}")]
    Pipeline {
        stage: &'static str,
        message: String,
    },

    // ---- rendering ---------------------------------------------------------------------------
    #[error("rendering failed on {adapter}: {message}")]
    Render { adapter: String, message: String },
    #[error("{path}: {message}")]
    NotAHierarchy { path: PathBuf, message: String },
    // ---- progressive transmission ----------------------------------------------------------
    #[error(transparent)]
    Stream(#[from] crate::progressive::StreamError),
}

impl Error {
    /// A stable, machine-readable name of the kind of error (snake case of the variant), as
    /// written in the status column of `shrinkwrap batch`'s summary.
    pub fn kind(&self) -> &'static str {
        match self {
            Error::Io { .. } => "io",
            Error::Write { .. } => "write",
            Error::UnsupportedFormat { .. } => "unsupported_format",
            Error::Parse { .. } => "parse",
            Error::EmptyMesh { .. } => "empty_mesh",
            Error::NonFiniteCoordinate { .. } => "non_finite_coordinate",
            Error::IndexOutOfRange { .. } => "index_out_of_range",
            Error::NotClosed { .. } => "not_closed",
            Error::NonManifoldEdge { .. } => "non_manifold_edge",
            Error::NonManifoldVertex { .. } => "non_manifold_vertex",
            Error::MultipleComponents { .. } => "multiple_components",
            Error::NotGenusZero { .. } => "not_genus_zero",
            Error::NotOrientable => "not_orientable",
            Error::DegenerateFaces { .. } => "degenerate_faces",
            Error::Parameterization(_) => "parameterization",
            Error::InvalidOption(_) => "invalid_option",
            Error::TooLarge { .. } => "too_large",
            Error::Pipeline { .. } => "pipeline",
            Error::NoGpuAdapter { .. } => "no_gpu_adapter",
            Error::GpuDevice { .. } => "gpu_device",
            Error::Render { .. } => "render",
            Error::NotAHierarchy { .. } => "not_a_hierarchy",
            Error::Stream(_) => "stream",
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What to do about [`Error::TooLarge`].
fn too_large_advice(fits: Option<u32>, given: bool) -> String {
    let more = if given {
        "give a larger --memory-limit"
    } else {
        "run where there is more memory"
    };
    match fits {
        Some(l) => format!("use --levels {l} or fewer, or {more}"),
        None => more.to_string(),
    }
}

/// A byte count in GiB: whole GiB from 10, one decimal from 1, two below.
fn gib(bytes: u64) -> String {
    let g = bytes as f64 / crate::memory::GIB;
    if g >= 10.0 {
        format!("{g:.0} GiB")
    } else if g >= 1.0 {
        format!("{g:.1} GiB")
    } else {
        format!("{g:.2} GiB")
    }
}

/// "1 hole", "5 holes"; "1 vertex", "2 vertices": a count in messages.
pub fn counted(n: usize, one: &str) -> String {
    if n == 1 {
        format!("1 {one}")
    } else if let Some(stem) = one.strip_suffix("ex") {
        format!("{n} {stem}ices")
    } else {
        format!("{n} {one}s")
    }
}
