// Kernels `relax` (density-weighted umbrella relaxation, paper eq. 1, Jacobi style) and
// `density` (average edge length at each vertex, measured on M). CPU references:
// src/kernels/relax.rs (`relax_invocation`, `density_invocation`), read them side by side.
// Loaded after common.wgsl.
//
// Arrays indexed by the invocation's own vertex (ring_offsets, normals, out) are bound as
// windows starting at vertex `chunk.first`; ring and fan as windows starting at ring slot
// `chunk.slot_base` (ring_offsets keeps global slot numbers); surface, sphere and density
// are bound whole (they are read at neighbours).

const MODE_SPHERE: u32 = 0u;
const MODE_SURFACE: u32 = 1u;
// sqrt(3)/2 as f32, bit for bit the Rust literal 0.866_025_4.
const HALF_SQRT3: f32 = 0x1.bb67aep-1f;

// Mirrors `kernels::RelaxParams` (16 bytes).
struct RelaxParams {
    vertex_count: u32,
    mode: u32,
    alpha: f32,
    shape: f32,
}

@group(0) @binding(0) var<uniform> params: RelaxParams;
@group(0) @binding(1) var<uniform> chunk: Chunk;
@group(0) @binding(2) var<storage, read> ring_offsets: array<u32>;
@group(0) @binding(3) var<storage, read> ring: array<u32>;
@group(0) @binding(4) var<storage, read> fan: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> surface: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> sphere: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read> density: array<f32>;
@group(0) @binding(8) var<storage, read> normals: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> out: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> density_out: array<f32>;

@compute @workgroup_size(64)
fn relax(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= chunk.count) {
        return;
    }
    let id = chunk.first + i;
    let lo = ring_offsets[i];
    let hi = ring_offsets[i + 1u];
    let sb = chunk.slot_base;
    var wsum = 0.0;
    for (var k = lo; k < hi; k++) {
        wsum += density[ring[k - sb]];
    }
    let p = surface[id].xyz;
    let s = sphere[id].xyz;
    if (wsum <= 0.0) {
        if (params.mode == MODE_SURFACE) {
            out[i] = surface[id];
        } else {
            out[i] = sphere[id];
        }
        return;
    }
    if (params.mode == MODE_SURFACE) {
        var centre = vec3<f32>(0.0);
        for (var k = lo; k < hi; k++) {
            let j = ring[k - sb];
            centre += surface[j].xyz * density[j];
        }
        let n = normals[i].xyz;
        // Shape term: the mean of the apexes that would make each incident face equilateral.
        var apex = vec3<f32>(0.0);
        for (var k = lo; k < hi; k++) {
            let ab = fan[k - sb];
            let pa = surface[ab.x].xyz;
            let pb = surface[ab.y].xyz;
            let e = pb - pa;
            let towards = normalize_or_zero3(cross3(n, e));
            // Two additions, left to right (lavapipe's compiler rewrites a + (b + c)).
            apex += (pa + pb) * 0.5;
            apex += towards * (HALF_SQRT3 * length3(e));
        }
        let count = f32(hi - lo);
        let mean = centre / wsum;
        let target_pos = mean + (apex / count - mean) * params.shape;
        let step = (target_pos - p) * params.alpha;
        // (p + step) - n (n·step), in this order: lavapipe's compiler rewrites p + (a - b).
        out[i] = vec4<f32>((p + step) - n * dot3(n, step), 0.0);
        return;
    }
    var centre_sphere = vec3<f32>(0.0);
    for (var k = lo; k < hi; k++) {
        let j = ring[k - sb];
        centre_sphere += sphere[j].xyz * density[j];
    }
    let step = (centre_sphere / wsum - s) * params.alpha;
    let moved = s + step;
    let len = length3(moved);
    if (len > 0.0) {
        out[i] = vec4<f32>(moved / len, 0.0);
    } else {
        out[i] = sphere[id];
    }
}

@compute @workgroup_size(64)
fn density_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= chunk.count) {
        return;
    }
    let id = chunk.first + i;
    let p = surface[id].xyz;
    let lo = ring_offsets[i];
    let hi = ring_offsets[i + 1u];
    var sum = 0.0;
    for (var k = lo; k < hi; k++) {
        sum += length3(surface[ring[k - chunk.slot_base]].xyz - p);
    }
    if (hi > lo) {
        density_out[i] = sum / f32(hi - lo);
    } else {
        density_out[i] = 0.0;
    }
}
