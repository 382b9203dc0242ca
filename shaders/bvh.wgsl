// The BVH both ray kernels traverse (src/kernels/bvh.rs): obvhs' Bvh2Node uploaded as is,
// and the fixed-size stack loop of `for_each_leaf_on_ray`. The including kernel defines
// `fn visit(face: u32) -> f32`, the body of the CPU reference's closure: it returns its reach
// r, and the segment is cut to [-r, r] from then on.

// Mirrors `kernels::BvhNode` (48 bytes). prim_count == 0: inner node with children
// first_index and first_index + 1; else a leaf of prim_indices[first_index ..][.. prim_count].
struct BvhNode {
    min: vec4<f32>,
    max: vec4<f32>,
    prim_count: u32,
    first_index: u32,
    pad: vec2<u32>, // `meta` in Rust (a reserved word in WGSL)
}

@group(0) @binding(3) var<storage, read> nodes: array<BvhNode>;
@group(0) @binding(4) var<storage, read> prim_indices: array<u32>;
@group(0) @binding(5) var<storage, read> mesh_vertices: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> mesh_faces: array<vec4<u32>>;

const STACK_SIZE: u32 = 64u;

// 1e-30 and 1e30 as f32, bit for bit the Rust literals.
const TINY: f32 = 0x1.4484c0p-100f;
const HUGE: f32 = 0x1.93e594p+99f;

fn safe_inverse(x: f32) -> f32 {
    if (abs(x) < TINY) {
        if ((bitcast<u32>(x) >> 31u) == 1u) {
            return -HUGE;
        }
        return HUGE;
    }
    return 1.0 / x;
}

fn triangle_corner(face: u32, k: u32) -> vec3<f32> {
    return mesh_vertices[mesh_faces[face][k]].xyz;
}

fn ray_hits_box(node: BvhNode, origin: vec3<f32>, inv_dir: vec3<f32>, tmin: f32, tmax: f32) -> bool {
    let lo = (node.min.xyz - origin) * inv_dir;
    let hi = (node.max.xyz - origin) * inv_dir;
    let a = select(hi, lo, lo < hi);
    let b = select(hi, lo, lo > hi);
    // glam's max_element / min_element: max(max(x, y), z) with a > b ? a : b.
    var t0 = select(a.y, a.x, a.x > a.y);
    t0 = select(a.z, t0, t0 > a.z);
    t0 = max(t0, tmin);
    var t1 = select(b.y, b.x, b.x < b.y);
    t1 = select(b.z, t1, t1 < b.z);
    t1 = min(t1, tmax);
    return t0 <= t1;
}

fn for_each_leaf_on_ray(origin: vec3<f32>, dir: vec3<f32>, tmin_in: f32, tmax_in: f32) {
    var tmin = tmin_in;
    var tmax = tmax_in;
    if (arrayLength(&nodes) == 0u) {
        return;
    }
    let inv_dir = vec3<f32>(safe_inverse(dir.x), safe_inverse(dir.y), safe_inverse(dir.z));
    var stack: array<u32, 64>;
    var sp = 1u;
    stack[0] = 0u;
    while (sp > 0u) {
        sp -= 1u;
        let node = nodes[stack[sp]];
        if (!ray_hits_box(node, origin, inv_dir, tmin, tmax)) {
            continue;
        }
        if (node.prim_count > 0u) {
            for (var slot = node.first_index; slot < node.first_index + node.prim_count; slot++) {
                let reach = visit(prim_indices[slot]);
                tmin = max(tmin, -reach);
                tmax = min(tmax, reach);
            }
        } else if (sp + 2u <= STACK_SIZE) {
            stack[sp] = node.first_index + 1u;
            stack[sp + 1u] = node.first_index;
            sp += 2u;
        }
    }
}
