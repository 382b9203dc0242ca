// Shared by the ray kernels (`sphere_eval`, `project`): the SurfacePoint layout, the
// triangle test and the barycentric interpolation. Prepended to each kernel at load time
// (src/gpu/mod.rs, `shader_source`); the Rust side is src/kernels/mod.rs and
// src/kernels/sphere_eval.rs.
//
// Vector arithmetic is spelled out (dot3, cross3, normalize3) in the operation order of
// glam's scalar Vec3, so that the CPU references and the shaders round identically where
// the platform does not fuse or approximate (lavapipe).

// Mirrors `kernels::SurfacePoint` (32 bytes).
struct SurfacePoint {
    pos: vec3<f32>,
    face: u32,
    uv: vec2<f32>,
    t: f32,
    hit: u32,
}

// Mirrors `gpu::Chunk` (16 bytes): which invocations this dispatch covers. Arrays indexed
// by the invocation id are bound as windows starting at `first`.
struct Chunk {
    first: u32,
    count: u32,
    slot_base: u32,
    zero: u32,
}

const NO_FACE: u32 = 0xffffffffu;

// `x`, unchanged (chunk.zero is 0), but opaque to the shader compiler: lavapipe's compiler
// applies algebraic rewrites that change rounding (it factors u + v = a·inv + b·inv into
// (a + b)·inv), and cannot see through an XOR with a value it does not know.
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ chunk.zero);
}

fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

fn cross3(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
}

fn length3(a: vec3<f32>) -> f32 {
    return sqrt(dot3(a, a));
}

// glam's `normalize`: a * (1 / |a|).
fn normalize3(a: vec3<f32>) -> vec3<f32> {
    return a * (1.0 / length3(a));
}

// glam's `normalize_or_zero`: zero unless 1/|a| is finite and positive.
fn normalize_or_zero3(a: vec3<f32>) -> vec3<f32> {
    let d = dot3(a, a);
    if (d > 0.0) {
        let r = 1.0 / sqrt(d);
        if (r > 0.0) {
            return a * r;
        }
    }
    return vec3<f32>(0.0);
}

// Möller–Trumbore without culling: (t, u, v, det) of the line o + t d against (a, b, c).
fn intersect_triangle(o: vec3<f32>, d: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> vec4<f32> {
    let e1 = b - a;
    let e2 = c - a;
    let p = cross3(d, e2);
    let det = dot3(e1, p);
    let inv = 1.0 / det;
    let s = o - a;
    let u = dot3(s, p) * inv;
    let q = cross3(s, e1);
    let v = dot3(d, q) * inv;
    let t = dot3(e2, q) * inv;
    return vec4<f32>(t, u, v, det);
}

// Clamp (u, v) onto the triangle and interpolate its corners: (position, clamped uv).
struct Interpolated {
    pos: vec3<f32>,
    uv: vec2<f32>,
}

fn interpolate(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, u_in: f32, v_in: f32) -> Interpolated {
    var u = max(u_in, 0.0);
    var v = max(v_in, 0.0);
    let s = u + v;
    if (s > 1.0) {
        u = u / s;
        v = v / s;
    }
    let w = 1.0 - u - v;
    return Interpolated(a * w + b * u + c * v, vec2<f32>(u, v));
}
