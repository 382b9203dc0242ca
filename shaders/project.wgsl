// Kernel `project`: the projection operator P (paper Sect. 4), the nearest front-facing hit
// on M along the ray's normal line, both ways. CPU reference: src/kernels/project.rs
// (`project_invocation`), same miss and tie rules. Loaded after common.wgsl and bvh.wgsl;
// the BVH bindings (3-6) hold M.

// Mirrors `kernels::ProjectRay` (32 bytes): origin.w is the farthest the point may move.
struct ProjectRay {
    origin: vec4<f32>,
    dir: vec4<f32>,
}

@group(0) @binding(0) var<uniform> chunk: Chunk;
@group(0) @binding(1) var<storage, read> rays: array<ProjectRay>;
@group(0) @binding(2) var<storage, read_write> out: array<SurfacePoint>;

// 1e-5 as f32, bit for bit `project::EDGE_EPS`.
const EDGE_EPS: f32 = 0x1.4f8b58p-17f;
var<private> ray_origin: vec3<f32>;
var<private> ray_dir: vec3<f32>;
var<private> ray_tmax: f32;
var<private> best_face: u32;
var<private> best_t: f32;
var<private> best_u: f32;
var<private> best_v: f32;

// Returns the reach: a face hit farther away than the best so far cannot win.
fn visit(face: u32) -> f32 {
    let a = triangle_corner(face, 0u);
    let b = triangle_corner(face, 1u);
    let c = triangle_corner(face, 2u);
    let r = intersect_triangle(ray_origin, ray_dir, a, b, c);
    let t = r.x;
    let u = r.y;
    let v = r.z;
    let det = r.w;
    // det = -d·n < 0: the face's normal points along d (it faces the way the vertex does).
    if (det < 0.0
        && u >= -EDGE_EPS
        && v >= -EDGE_EPS
        && opaque(u) + opaque(v) <= 1.0 + EDGE_EPS
        && abs(t) <= ray_tmax
        && (abs(t) < abs(best_t) || (abs(t) == abs(best_t) && face < best_face))) {
        best_t = t;
        best_face = face;
        best_u = u;
        best_v = v;
    }
    if (best_face == NO_FACE) {
        return ray_tmax;
    }
    return abs(best_t);
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= chunk.count) {
        return;
    }
    let ray = rays[i];
    ray_origin = ray.origin.xyz;
    ray_dir = ray.dir.xyz;
    ray_tmax = ray.origin.w;
    best_face = NO_FACE;
    best_t = bitcast<f32>(0x7f800000u); // +inf
    best_u = 0.0;
    best_v = 0.0;
    for_each_leaf_on_ray(ray_origin, ray_dir, -ray_tmax, ray_tmax);
    if (best_face == NO_FACE) {
        out[i] = SurfacePoint(vec3<f32>(0.0), NO_FACE, vec2<f32>(0.0), 0.0, 0u);
        return;
    }
    let f = mesh_faces[best_face];
    let p = interpolate(mesh_vertices[f.x].xyz, mesh_vertices[f.y].xyz, mesh_vertices[f.z].xyz, best_u, best_v);
    out[i] = SurfacePoint(p.pos, best_face, p.uv, best_t, 1u);
}
