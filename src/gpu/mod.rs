//! The GPU backend: the kernels of [`crate::kernels`] as WGSL compute shaders through wgpu.
//!
//! - [`request_device`] finds an adapter (a hardware GPU first; a software one such as Mesa's
//!   lavapipe only when allowed) and opens a device, or returns [`Error::NoGpuAdapter`];
//! - [`GpuKernels::new`] takes any device and queue (tests and benches pass their own), compiles
//!   every pipeline once, and implements [`Kernels`] over them;
//! - [`select`] turns `--backend cpu|gpu|auto` into kernels and says which and why.
//!
//! The dispatch code of each kernel lives beside its CPU reference (`src/kernels/<stage>.rs`);
//! this module holds what they share: shader sources, buffers, the split of large arrays into
//! dispatches ([`plan_chunks`]), and [`Job`], a recorded set of dispatches that can be run
//! again on resident buffers (ping-pong, benchmarks).
//!
//! Large arrays: arrays indexed by the invocation id (queries, rays, outputs, per-vertex
//! arrays and the CSR rings of a vertex range) are bound as windows of at most the storage
//! binding limit (`max_storage_buffer_binding_size`, 128 MiB by default) and dispatched chunk by
//! chunk. Arrays read at arbitrary indices (BVH nodes, mesh vertices, the positions relax
//! reads at neighbours) are bound whole; where one exceeds the device's limit (or the device
//! fails) the call runs on the CPU reference instead, and [`Kernels::name`] reports how many
//! calls did.

use crate::kernels::{self, CpuKernels, Kernels, MeshBvh, ProjectRay, RelaxParams, SurfacePoint};
use crate::kernels::{BvhNode, Vec4};
use crate::{Error, Result};
use bytemuck::{Pod, Zeroable};
use std::borrow::Cow;
use std::num::NonZeroU64;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use wgpu::util::DeviceExt;

/// Which invocations one dispatch covers. Mirrors WGSL `struct Chunk` (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct Chunk {
    /// Global id of the first invocation; per-invocation arrays are bound from here.
    pub first: u32,
    /// Invocations in this dispatch.
    pub count: u32,
    /// First CSR slot of the bound ring/fan windows (relax, density).
    pub slot_base: u32,
    /// Always 0: the shaders XOR float bits with it to keep the compiler from re-associating
    /// (`opaque` in common.wgsl).
    pub zero: u32,
}

/// Threads per workgroup of every kernel (`@workgroup_size(64)`).
pub const WORKGROUP: u32 = 64;
/// Chunk starts are multiples of this many invocations, so that every window's byte offset
/// (stride ≥ 4 bytes) is a multiple of the 256-byte storage offset alignment.
pub const GRANULE: u32 = 64;

/// A kernel stage and its WGSL source, as loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Relax,
    SphereEval,
    Project,
}

impl Stage {
    pub const ALL: [Stage; 3] = [Stage::Relax, Stage::SphereEval, Stage::Project];
    pub fn name(self) -> &'static str {
        match self {
            Stage::Relax => "relax",
            Stage::SphereEval => "sphere_eval",
            Stage::Project => "project",
        }
    }
}

const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");
const BVH_WGSL: &str = include_str!("../../shaders/bvh.wgsl");
const RELAX_WGSL: &str = include_str!("../../shaders/relax.wgsl");
const SPHERE_EVAL_WGSL: &str = include_str!("../../shaders/sphere_eval.wgsl");
const PROJECT_WGSL: &str = include_str!("../../shaders/project.wgsl");

/// The WGSL module of a stage exactly as it is compiled: `common.wgsl`, then `bvh.wgsl` for
/// the ray kernels, then the stage's own file.
pub fn shader_source(stage: Stage) -> String {
    match stage {
        Stage::Relax => [COMMON_WGSL, RELAX_WGSL].join("\n"),
        Stage::SphereEval => [COMMON_WGSL, BVH_WGSL, SPHERE_EVAL_WGSL].join("\n"),
        Stage::Project => [COMMON_WGSL, BVH_WGSL, PROJECT_WGSL].join("\n"),
    }
}

// ---- adapter and device ----------------------------------------------------------------------

/// What the adapter search may return.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterPolicy {
    /// Only a hardware GPU (discrete, integrated or virtual).
    HardwareOnly,
    /// A hardware GPU if there is one, else a software adapter (lavapipe, llvmpipe, WARP).
    AllowSoftware,
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?}{})",
        info.name,
        info.backend,
        info.device_type,
        if info.driver_info.is_empty() {
            String::new()
        } else {
            format!(", {}", info.driver_info)
        }
    )
}

/// Rank of an adapter type: lower is preferred; `None` for types we never use.
fn rank(t: wgpu::DeviceType, policy: AdapterPolicy) -> Option<u8> {
    match t {
        wgpu::DeviceType::DiscreteGpu => Some(0),
        wgpu::DeviceType::IntegratedGpu => Some(1),
        wgpu::DeviceType::VirtualGpu => Some(2),
        wgpu::DeviceType::Other => Some(3),
        wgpu::DeviceType::Cpu => (policy == AdapterPolicy::AllowSoftware).then_some(4),
    }
}

/// Find an adapter under `policy` and open a device on it with the adapter's buffer-size
/// limits (the rest at wgpu's defaults).
pub fn request_device(
    policy: AdapterPolicy,
) -> Result<(wgpu::Device, wgpu::Queue, wgpu::AdapterInfo)> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    let found: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
    let best = adapters
        .into_iter()
        .filter_map(|a| {
            let info = a.get_info();
            let ok = a
                .get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS);
            rank(info.device_type, policy)
                .filter(|_| ok)
                .map(|r| (r, a))
        })
        .min_by_key(|(r, _)| *r)
        .map(|(_, a)| a);
    let Some(adapter) = best else {
        return Err(Error::NoGpuAdapter {
            wanted: match policy {
                AdapterPolicy::HardwareOnly => "hardware GPU",
                AdapterPolicy::AllowSoftware => "GPU (hardware or software)",
            },
            found: if found.is_empty() {
                "none".into()
            } else {
                found.join("; ")
            },
        });
    };
    let info = adapter.get_info();
    let al = adapter.limits();
    let limits = wgpu::Limits {
        max_storage_buffer_binding_size: al.max_storage_buffer_binding_size,
        max_buffer_size: al.max_buffer_size,
        ..wgpu::Limits::default()
    };
    let desc = wgpu::DeviceDescriptor {
        label: Some("shrinkwrap"),
        required_limits: limits,
        ..Default::default()
    };
    let (device, queue) =
        pollster::block_on(adapter.request_device(&desc)).map_err(|e| Error::GpuDevice {
            adapter: describe(&info),
            message: e.to_string(),
        })?;
    Ok((device, queue, info))
}

/// Is this Mesa's software rasterizer (lavapipe / llvmpipe)? Its results are compared with
/// the CPU references bit for bit.
pub fn is_lavapipe(info: &wgpu::AdapterInfo) -> bool {
    let n = format!("{} {}", info.name, info.driver).to_ascii_lowercase();
    info.device_type == wgpu::DeviceType::Cpu && (n.contains("llvmpipe") || n.contains("lavapipe"))
}

// ---- backend selection -----------------------------------------------------------------------

/// `--backend`: where the kernels run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Backend {
    /// The CPU references on all cores.
    Cpu,
    /// A GPU: hardware if present, else a software adapter (lavapipe); an error if none.
    Gpu,
    /// A hardware GPU if present, else the CPU.
    #[default]
    Auto,
}

impl std::str::FromStr for Backend {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Backend::Cpu),
            "gpu" => Ok(Backend::Gpu),
            "auto" => Ok(Backend::Auto),
            _ => Err(Error::InvalidOption(format!(
                "--backend {s}: choose cpu, gpu or auto"
            ))),
        }
    }
}

/// The kernels a run uses, and what to tell the user about them.
pub struct Selected {
    pub kernels: Box<dyn Kernels>,
    /// "cpu" or "gpu".
    pub kind: &'static str,
    /// The adapter's name, backend and type (GPU only).
    pub adapter: Option<String>,
    /// One line: which backend, and why.
    pub message: String,
}

/// Choose kernels for `backend`. `Gpu` fails with [`Error::NoGpuAdapter`] when no adapter
/// exists; `Auto` falls back to the CPU, saying why.
pub fn select(backend: Backend) -> Result<Selected> {
    let cpu = |message: String| Selected {
        kernels: Box::new(CpuKernels),
        kind: "cpu",
        adapter: None,
        message,
    };
    let policy = match backend {
        Backend::Cpu => {
            return Ok(cpu(format!(
                "backend: {} (--backend cpu)",
                CpuKernels.name()
            )));
        }
        Backend::Gpu => AdapterPolicy::AllowSoftware,
        Backend::Auto => AdapterPolicy::HardwareOnly,
    };
    match request_device(policy) {
        Ok((device, queue, info)) => {
            let gpu = GpuKernels::new(device, queue, info.clone());
            Ok(Selected {
                message: format!("backend: gpu on adapter {}", describe(&info)),
                adapter: Some(describe(&info)),
                kernels: Box::new(gpu),
                kind: "gpu",
            })
        }
        Err(Error::NoGpuAdapter { found, .. }) if backend == Backend::Auto => Ok(cpu(format!(
            "backend: {} (auto: no hardware GPU adapter; adapters seen: {found}; --backend gpu runs on a software adapter if there is one)",
            CpuKernels.name()
        ))),
        Err(e) => Err(e),
    }
}

// ---- splitting ------------------------------------------------------------------------------

/// One dispatch of a split kernel: invocations `first .. first + count`, and for CSR kernels
/// the ring slots `slot_base .. slot_end` its windows cover (`slot_base` aligned down).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkPlan {
    pub first: u32,
    pub count: u32,
    pub slot_base: u32,
    pub slot_end: u32,
}

/// Bytes of a window of `count` elements of `stride` bytes, as planned: one element of slack
/// (ring_offsets binds count + 1) and never under 16 bytes.
fn window_bytes(count: u64, stride: u64) -> u64 {
    ((count + 1) * stride).max(16)
}

/// Split `n` invocations into dispatches whose windows all fit in `limit` bytes.
///
/// `strides`: bytes per invocation of each per-invocation array; `csr`: the ring offsets
/// (n + 1 entries) and the bytes per slot of each slot-indexed array. Chunks start at
/// multiples of [`GRANULE`]; slot windows start at a multiple of 64 slots. At most
/// `max_count` invocations per chunk (the dispatch size limit). `None` when even one granule
/// does not fit.
pub fn plan_chunks(
    n: usize,
    strides: &[u64],
    csr: Option<(&[u32], &[u64])>,
    limit: u64,
    max_count: u32,
) -> Option<Vec<ChunkPlan>> {
    let g = GRANULE as usize;
    let max_count = (max_count as usize / g * g).max(g);
    let slot_align = 64u32;
    let fits = |first: usize, end: usize| -> bool {
        let count = (end - first) as u64;
        if strides.iter().any(|&s| window_bytes(count, s) > limit) {
            return false;
        }
        if let Some((offsets, slot_strides)) = csr {
            let base = offsets[first] / slot_align * slot_align;
            let slots = (offsets[end] - base) as u64;
            if slot_strides.iter().any(|&s| window_bytes(slots, s) > limit) {
                return false;
            }
        }
        true
    };
    let mut out = Vec::new();
    let mut first = 0usize;
    while first < n {
        // Grow by granules while the windows fit.
        let mut end = (first + g).min(n);
        if !fits(first, end) {
            return None;
        }
        let mut step = g;
        // Exponential search, then back off: O(log n) checks per chunk.
        loop {
            let next = (end + step).min(n).min(first + max_count);
            if next == end || !fits(first, next) {
                if step == g {
                    break;
                }
                step /= 2;
                step = step / g * g;
                step = step.max(g);
                continue;
            }
            end = next;
            step *= 2;
        }
        let (slot_base, slot_end) = match csr {
            Some((offsets, _)) => (offsets[first] / slot_align * slot_align, offsets[end]),
            None => (0, 0),
        };
        out.push(ChunkPlan {
            first: first as u32,
            count: (end - first) as u32,
            slot_base,
            slot_end,
        });
        first = end;
    }
    Some(out)
}

/// Why a call could not run on the GPU (the [`Kernels`] methods then run the CPU reference).
#[derive(Debug)]
pub enum GpuFailure {
    /// An array bound whole is larger than the device's storage binding limit.
    WholeArrayTooLarge { what: &'static str, bytes: u64 },
    /// Even one granule of invocations does not fit the window limit.
    WindowTooSmall { limit: u64 },
    /// The device failed while waiting or reading back (lost, out of memory, timed out).
    Device(String),
}

// ---- buffers and jobs -----------------------------------------------------------------------

/// A storage buffer and the byte length of its contents.
#[derive(Clone, Debug)]
pub struct Array {
    pub buffer: wgpu::Buffer,
    pub bytes: u64,
    pub stride: u64,
}

impl Array {
    /// The whole array as a binding (at least 16 bytes: empty arrays hold a dummy element).
    pub fn whole(&self) -> wgpu::BindingResource<'_> {
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &self.buffer,
            offset: 0,
            size: NonZeroU64::new(self.bytes.max(self.stride)),
        })
    }
    /// Elements `first .. first + count` (at least one element is bound).
    pub fn window(&self, first: u64, count: u64) -> wgpu::BindingResource<'_> {
        let size = (count.max(1) * self.stride).min(self.buffer.size() - first * self.stride);
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &self.buffer,
            offset: first * self.stride,
            size: NonZeroU64::new(size),
        })
    }
}

/// One recorded dispatch.
#[derive(Clone, Debug)]
pub struct Dispatch {
    pub pipeline: wgpu::ComputePipeline,
    pub bind_group: wgpu::BindGroup,
    pub invocations: u32,
}

/// A kernel call on resident buffers: its dispatches (one per chunk) and the array it writes.
/// [`GpuKernels::run`] replays it; [`GpuKernels::read`] downloads the output.
#[derive(Clone, Debug)]
pub struct Job {
    pub dispatches: Vec<Dispatch>,
    pub output: Array,
}

pub(crate) struct Pipelines {
    pub(crate) relax: wgpu::ComputePipeline,
    pub(crate) density: wgpu::ComputePipeline,
    pub(crate) sphere_eval: wgpu::ComputePipeline,
    pub(crate) project: wgpu::ComputePipeline,
}

/// A BVH as uploaded.
#[derive(Clone)]
pub struct BvhBuffers {
    pub nodes: Array,
    pub prim_indices: Array,
    pub vertices: Array,
    pub faces: Array,
}

#[derive(Default)]
struct Cache {
    /// Uploaded BVHs by `MeshBvh::id` (the pipeline uses two: M and M').
    bvhs: Vec<(u64, BvhBuffers)>,
    /// The last `surface` array of sphere_eval, by content.
    surface: Option<(Vec<Vec4>, Array)>,
}

/// The kernels on a wgpu device. Pipelines are compiled once, in [`GpuKernels::new`].
pub struct GpuKernels {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub(crate) pipelines: Pipelines,
    /// Largest window of a per-invocation array, in bytes (the device's storage binding
    /// limit unless lowered with [`GpuKernels::with_window_limit`]).
    window_limit: u64,
    cache: Mutex<Cache>,
    /// Held from a submission to the end of its wait and readback: calls from several
    /// threads (the base choice probes its candidates side by side) take turns on the
    /// device, so that one thread's poll cannot complete another's mapping under it.
    submissions: Mutex<()>,
    cpu_fallbacks: AtomicUsize,
}

impl GpuKernels {
    /// Compile every kernel on `device` (the device and queue come from [`request_device`]
    /// or from the caller).
    pub fn new(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Self {
        let module = |stage: Stage| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(stage.name()),
                source: wgpu::ShaderSource::Wgsl(Cow::Owned(shader_source(stage))),
            })
        };
        let pipeline = |m: &wgpu::ShaderModule, entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: m,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let relax_module = module(Stage::Relax);
        let pipelines = Pipelines {
            relax: pipeline(&relax_module, "relax"),
            density: pipeline(&relax_module, "density_main"),
            sphere_eval: pipeline(&module(Stage::SphereEval), "main"),
            project: pipeline(&module(Stage::Project), "main"),
        };
        let window_limit = device.limits().max_storage_buffer_binding_size;
        Self {
            device,
            queue,
            info,
            pipelines,
            window_limit,
            cache: Mutex::new(Cache::default()),
            submissions: Mutex::new(()),
            cpu_fallbacks: AtomicUsize::new(0),
        }
    }

    /// Open a device under `policy` and compile the kernels.
    pub fn request(policy: AdapterPolicy) -> Result<Self> {
        let (device, queue, info) = request_device(policy)?;
        Ok(Self::new(device, queue, info))
    }

    /// Lower the window limit (bytes) of per-invocation arrays, to exercise the splitting of
    /// large arrays on small inputs.
    pub fn with_window_limit(mut self, bytes: u64) -> Self {
        self.window_limit = bytes.min(self.window_limit);
        self
    }

    /// Calls that ran on the CPU reference because an array bound whole was too large.
    pub fn cpu_fallbacks(&self) -> usize {
        self.cpu_fallbacks.load(Ordering::Relaxed)
    }

    pub(crate) fn whole_limit(&self) -> u64 {
        self.device.limits().max_storage_buffer_binding_size
    }

    pub(crate) fn plan(
        &self,
        n: usize,
        strides: &[u64],
        csr: Option<(&[u32], &[u64])>,
    ) -> std::result::Result<Vec<ChunkPlan>, GpuFailure> {
        let max_count = self.device.limits().max_compute_workgroups_per_dimension * WORKGROUP;
        plan_chunks(n, strides, csr, self.window_limit, max_count).ok_or(
            GpuFailure::WindowTooSmall {
                limit: self.window_limit,
            },
        )
    }

    pub(crate) fn check_whole(
        &self,
        what: &'static str,
        bytes: usize,
    ) -> std::result::Result<(), GpuFailure> {
        let bytes = bytes as u64;
        if bytes > self.whole_limit() || bytes > self.device.limits().max_buffer_size {
            Err(GpuFailure::WholeArrayTooLarge { what, bytes })
        } else {
            Ok(())
        }
    }

    /// Upload `data` as a storage buffer (a dummy element when empty).
    pub fn upload<T: Pod>(&self, label: &str, data: &[T]) -> Array {
        let stride = std::mem::size_of::<T>() as u64;
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let mut padded;
        let contents = if bytes.len() < 16 {
            padded = bytes.to_vec();
            padded.resize(16, 0);
            &padded[..]
        } else {
            bytes
        };
        let buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            });
        Array {
            buffer,
            bytes: bytes.len() as u64,
            stride,
        }
    }

    /// An uninitialised output buffer of `n` elements of `T`.
    pub fn output<T: Pod>(&self, label: &str, n: usize) -> Array {
        let stride = std::mem::size_of::<T>() as u64;
        let bytes = n as u64 * stride;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(16).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Array {
            buffer,
            bytes,
            stride,
        }
    }

    /// The `Chunk` uniform of one planned dispatch (`slot_base` is 0 for non-CSR kernels).
    pub(crate) fn chunk_uniform(&self, c: &ChunkPlan) -> wgpu::Buffer {
        self.uniform(
            "chunk",
            &Chunk {
                first: c.first,
                count: c.count,
                slot_base: c.slot_base,
                zero: 0,
            },
        )
    }

    pub(crate) fn uniform<T: Pod>(&self, label: &str, value: &T) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::bytes_of(value),
                usage: wgpu::BufferUsages::UNIFORM,
            })
    }

    pub(crate) fn bind_group(
        &self,
        pipeline: &wgpu::ComputePipeline,
        entries: &[(u32, wgpu::BindingResource<'_>)],
    ) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = entries
            .iter()
            .map(|(binding, resource)| wgpu::BindGroupEntry {
                binding: *binding,
                resource: resource.clone(),
            })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        })
    }

    /// The BVH's buffers, uploaded once per `MeshBvh` (cached by its id).
    pub fn bvh_buffers(&self, bvh: &MeshBvh) -> std::result::Result<BvhBuffers, GpuFailure> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, b)) = cache.bvhs.iter().find(|(id, _)| *id == bvh.id()) {
            return Ok(b.clone());
        }
        self.check_whole("BVH nodes", std::mem::size_of_val(&bvh.nodes[..]))?;
        self.check_whole(
            "BVH primitives",
            std::mem::size_of_val(&bvh.prim_indices[..]),
        )?;
        self.check_whole("mesh vertices", std::mem::size_of_val(&bvh.vertices[..]))?;
        self.check_whole("mesh faces", std::mem::size_of_val(&bvh.faces[..]))?;
        let b = BvhBuffers {
            nodes: self.upload::<BvhNode>("bvh nodes", &bvh.nodes),
            prim_indices: self.upload("bvh prim_indices", &bvh.prim_indices),
            vertices: self.upload("mesh vertices", &bvh.vertices),
            faces: self.upload("mesh faces", &bvh.faces),
        };
        if cache.bvhs.len() >= 4 {
            cache.bvhs.remove(0);
        }
        cache.bvhs.push((bvh.id(), b.clone()));
        Ok(b)
    }

    /// Record a ray kernel (`project`, `sphere_eval`): one invocation per element of `input`
    /// (binding 1, windowed per chunk), its `SurfacePoint` (binding 2, windowed), the BVH
    /// (bindings 3–6, whole) and `extra` whole arrays from binding 7 on.
    pub(crate) fn ray_job<T: Pod>(
        &self,
        pipeline: &wgpu::ComputePipeline,
        labels: [&str; 2],
        input: &[T],
        bvh: &BvhBuffers,
        extra: &[&Array],
    ) -> std::result::Result<Job, GpuFailure> {
        let strides = [
            std::mem::size_of::<T>() as u64,
            std::mem::size_of::<SurfacePoint>() as u64,
        ];
        let plan = self.plan(input.len(), &strides, None)?;
        let input_a = self.upload(labels[0], input);
        let out = self.output::<SurfacePoint>(labels[1], input.len());
        let dispatches = plan
            .iter()
            .map(|c| {
                let chunk = self.chunk_uniform(c);
                let (first, count) = (c.first as u64, c.count as u64);
                let mut entries = vec![
                    (0, chunk.as_entire_binding()),
                    (1, input_a.window(first, count)),
                    (2, out.window(first, count)),
                    (3, bvh.nodes.whole()),
                    (4, bvh.prim_indices.whole()),
                    (5, bvh.vertices.whole()),
                    (6, bvh.faces.whole()),
                ];
                entries.extend((7..).zip(extra.iter().map(|a| a.whole())));
                Dispatch {
                    pipeline: pipeline.clone(),
                    bind_group: self.bind_group(pipeline, &entries),
                    invocations: c.count,
                }
            })
            .collect();
        Ok(Job {
            dispatches,
            output: out,
        })
    }

    /// `data` uploaded, reusing the last upload when the contents are the same.
    pub(crate) fn cached_surface(&self, data: &[Vec4]) -> std::result::Result<Array, GpuFailure> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((c, a)) = &cache.surface
            && c[..] == data[..]
        {
            return Ok(a.clone());
        }
        self.check_whole("surface vertices", std::mem::size_of_val(data))?;
        let a = self.upload("surface", data);
        cache.surface = Some((data.to_vec(), a.clone()));
        Ok(a)
    }

    fn encode(&self, encoder: &mut wgpu::CommandEncoder, job: &Job) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: None,
            timestamp_writes: None,
        });
        for d in &job.dispatches {
            pass.set_pipeline(&d.pipeline);
            pass.set_bind_group(0, &d.bind_group, &[]);
            pass.dispatch_workgroups(d.invocations.div_ceil(WORKGROUP), 1, 1);
        }
    }

    fn wait(&self) -> std::result::Result<(), GpuFailure> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| GpuFailure::Device(e.to_string()))
    }

    /// Run `jobs` in order (one compute pass each, so each sees the writes of the one before)
    /// and wait for them.
    pub fn run(&self, jobs: &[&Job]) -> std::result::Result<(), GpuFailure> {
        let _turn = self.submissions.lock().unwrap_or_else(|e| e.into_inner());
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        for job in jobs {
            self.encode(&mut encoder, job);
        }
        self.queue.submit([encoder.finish()]);
        self.wait()
    }

    /// Download the first `n` elements of an array.
    pub fn read<T: Pod>(&self, array: &Array, n: usize) -> std::result::Result<Vec<T>, GpuFailure> {
        self.run_and_read(&[], array, n)
    }

    /// Run `jobs`, then download the first `n` elements of `array`, in one submission.
    pub fn run_and_read<T: Pod>(
        &self,
        jobs: &[&Job],
        array: &Array,
        n: usize,
    ) -> std::result::Result<Vec<T>, GpuFailure> {
        let bytes = (n * std::mem::size_of::<T>()) as u64;
        let _turn = self.submissions.lock().unwrap_or_else(|e| e.into_inner());
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        for job in jobs {
            self.encode(&mut encoder, job);
        }
        if bytes == 0 {
            self.queue.submit([encoder.finish()]);
            self.wait()?;
            return Ok(Vec::new());
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(&array.buffer, 0, &staging, 0, bytes);
        self.queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let mapped = std::sync::Arc::new(Mutex::new(None));
        let flag = mapped.clone();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            *flag.lock().unwrap_or_else(|e| e.into_inner()) = Some(r.is_ok());
        });
        self.wait()?;
        if *mapped.lock().unwrap_or_else(|e| e.into_inner()) != Some(true) {
            return Err(GpuFailure::Device(
                "the readback buffer could not be mapped".into(),
            ));
        }
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuFailure::Device(e.to_string()))?;
            bytemuck::pod_collect_to_vec(&view[..])
        };
        staging.unmap();
        Ok(out)
    }

    /// Run one job and download its output (`n` elements).
    pub fn execute<T: Pod>(&self, job: &Job, n: usize) -> std::result::Result<Vec<T>, GpuFailure> {
        self.run_and_read(&[job], &job.output, n)
    }

    /// Count a call that runs on the CPU reference instead (reported by [`Kernels::name`]).
    fn fallback(&self, _why: GpuFailure) {
        self.cpu_fallbacks.fetch_add(1, Ordering::Relaxed);
    }
}

impl Kernels for GpuKernels {
    fn name(&self) -> String {
        let n = self.cpu_fallbacks();
        let mut s = format!("gpu: {}", describe(&self.info));
        if n > 0 {
            s += &format!(
                "; {} ran on the CPU reference (an array over the device's limits, or a device failure)",
                crate::error::counted(n, "kernel call")
            );
        }
        s
    }

    fn relax(
        &self,
        params: &RelaxParams,
        ring_offsets: &[u32],
        ring: &[u32],
        fan: &[[u32; 2]],
        surface: &[Vec4],
        sphere: &[Vec4],
        density: &[f32],
        normals: &[Vec4],
        out: &mut Vec<Vec4>,
    ) {
        let n = params.vertex_count as usize;
        match self
            .relax_job(
                params,
                ring_offsets,
                ring,
                fan,
                &self.upload("surface", surface),
                &self.upload("sphere", sphere),
                density,
                normals,
            )
            .and_then(|job| self.execute(&job, n))
        {
            Ok(v) => *out = v,
            Err(why) => {
                self.fallback(why);
                kernels::relax(
                    params,
                    ring_offsets,
                    ring,
                    fan,
                    surface,
                    sphere,
                    density,
                    normals,
                    out,
                )
            }
        }
    }

    fn density(&self, ring_offsets: &[u32], ring: &[u32], surface: &[Vec4], out: &mut Vec<f32>) {
        let n = ring_offsets.len().saturating_sub(1);
        match self
            .density_job(ring_offsets, ring, &self.upload("surface", surface))
            .and_then(|job| self.execute(&job, n))
        {
            Ok(v) => *out = v,
            Err(why) => {
                self.fallback(why);
                kernels::density(ring_offsets, ring, surface, out)
            }
        }
    }

    fn sphere_eval(
        &self,
        queries: &[Vec4],
        sphere: &MeshBvh,
        surface: &[Vec4],
    ) -> Vec<SurfacePoint> {
        let run = |job: Option<Job>| job.map(|j| self.execute(&j, queries.len())).transpose();
        match self.sphere_eval_job(queries, sphere, surface).and_then(run) {
            Ok(Some(v)) => v,
            Ok(None) => kernels::sphere_eval(queries, sphere, surface),
            Err(why) => {
                self.fallback(why);
                kernels::sphere_eval(queries, sphere, surface)
            }
        }
    }

    fn project(&self, rays: &[ProjectRay], mesh: &MeshBvh) -> Vec<SurfacePoint> {
        let run = |job: Option<Job>| job.map(|j| self.execute(&j, rays.len())).transpose();
        match self.project_job(rays, mesh).and_then(run) {
            Ok(Some(v)) => v,
            Ok(None) => kernels::project(rays, mesh),
            Err(why) => {
                self.fallback(why);
                kernels::project(rays, mesh)
            }
        }
    }
}
