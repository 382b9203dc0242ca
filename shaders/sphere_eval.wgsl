// Kernel `sphere_eval`: F(q') for points q' on the unit sphere (paper Sect. 6). CPU
// reference: src/kernels/sphere_eval.rs (`sphere_eval_invocation`). Loaded after
// common.wgsl and bvh.wgsl; the BVH bindings (3-6) hold M' (the sphere image).

@group(0) @binding(0) var<uniform> chunk: Chunk;
@group(0) @binding(1) var<storage, read> queries: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> out: array<SurfacePoint>;
// Vertices of M (same faces as M').
@group(0) @binding(7) var<storage, read> surface: array<vec4<f32>>;

// Smallest barycentric weight at which a query inside its hinted face is answered without the
// traversal (HINT_MARGIN in the CPU reference): the faces of M' do not overlap.
const HINT_MARGIN: f32 = 1e-3;

var<private> ray_dir: vec3<f32>;
var<private> best_face: u32;
var<private> best_score: f32;
var<private> best_u: f32;
var<private> best_v: f32;

var<private> has_hint: bool;

// Returns the reach (Best::reach): nothing more once a face holds a hinted q by HINT_MARGIN.
fn visit(face: u32) -> f32 {
    let a = triangle_corner(face, 0u);
    let b = triangle_corner(face, 1u);
    let c = triangle_corner(face, 2u);
    let r = intersect_triangle(vec3<f32>(0.0), ray_dir, a, b, c);
    let t = r.x;
    // Opaque: 1 - u - v must round as on the CPU (see common.wgsl).
    let u = opaque(r.y);
    let v = opaque(r.z);
    let det = r.w;
    // det = -d·n: the ray leaves the centre and meets M' from inside (outward normal).
    if (det < 0.0 && t > 0.0) {
        let score = min(min(u, v), 1.0 - u - v);
        if (score > best_score || (score == best_score && face < best_face)) {
            best_score = score;
            best_face = face;
            best_u = u;
            best_v = v;
        }
    }
    if (has_hint && best_score >= HINT_MARGIN) {
        return -1.0;
    }
    return HUGE;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= chunk.count) {
        return;
    }
    let q = queries[i].xyz;
    // w = face + 1 hints the face of M' expected to hold q (0: no hint).
    let hint = queries[i].w;
    ray_dir = q;
    best_face = NO_FACE;
    best_score = bitcast<f32>(0xff800000u); // -inf
    best_u = 0.0;
    best_v = 0.0;
    has_hint = hint >= 1.0;
    if (has_hint && u32(hint) - 1u < arrayLength(&mesh_faces)) {
        visit(u32(hint) - 1u);
    }
    if (best_score < HINT_MARGIN) {
        best_face = NO_FACE;
        best_score = bitcast<f32>(0xff800000u); // -inf
        best_u = 0.0;
        best_v = 0.0;
        for_each_leaf_on_ray(vec3<f32>(0.0), q, 0.0, 4.0);
    }
    if (best_face == NO_FACE) {
        out[i] = SurfacePoint(vec3<f32>(0.0), NO_FACE, vec2<f32>(0.0), 0.0, 0u);
        return;
    }
    let f = mesh_faces[best_face];
    let p = interpolate(surface[f.x].xyz, surface[f.y].xyz, surface[f.z].xyz, best_u, best_v);
    out[i] = SurfacePoint(p.pos, best_face, p.uv, best_score, 1u);
}
