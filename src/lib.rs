//! shrinkwrap: remeshing of closed genus-zero triangle meshes into meshes with subdivision
//! connectivity, after Kobbelt, Vorsatz, Labsik & Seidel, "A Shrink Wrapping Approach to
//! Remeshing Polygonal Surfaces" (Eurographics 1999).
//!
//! The pipeline, one module per stage:
//! - [`mesh`]: the triangle mesh, its I/O and the validation of the input (Sect. 2);
//! - [`sphere`]: the bijective parameterization of M over the unit sphere (Sect. 6);
//! - [`base`]: the base mesh S0 with equal-area cells (Sect. 6);
//! - [`subdivide`]: the 1-to-4 split that links the levels (Sect. 2);
//! - [`kernels`]: the heavy loops (umbrella relaxation, sphere evaluation, ray projection) as
//!   CPU references of the GPU kernels (Sect. 4, 7);
//! - [`gpu`]: the same kernels in WGSL through wgpu (adapter choice, buffers, dispatch);
//! - [`wrap`]: the multi-level shrink wrapping that drives them (Sect. 4, 7);
//! - [`metrics`]: distances and shape statistics of the result;
//! - [`progressive`]: progressive, loss-tolerant transmission of the result (Sect. 8.1).
//!
//! Tools around the pipeline: [`render`] (offscreen pictures through wgpu) and [`batch`]
//! (whole datasets, one child process per mesh).

pub mod base;
pub mod batch;
pub mod error;
pub mod gpu;
pub mod kernels;
pub mod memory;
pub mod mesh;
pub mod remesh;
pub mod shapes;

pub mod metrics;
pub mod progressive;
pub mod render;
pub mod sphere;
pub mod subdivide;
pub mod wrap;

pub use error::{Error, Result};
pub use mesh::TriMesh;

pub use remesh::{Options, Remeshed, Summary, remesh};
