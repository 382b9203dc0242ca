// Offscreen picture of a triangle mesh: flat shading with the wireframe overlaid.
// CPU side: src/render/gpu.rs (layouts `Camera` and `RenderVertex` in src/render/mod.rs).
//
// The vertex buffer is not indexed: vertices 3f, 3f+1, 3f+2 are the corners of face f, so the
// corner of a vertex is `vertex_index % 3` and gives it a barycentric coordinate (1,0,0),
// (0,1,0) or (0,0,1). In the fragment shader the smallest barycentric coordinate divided by its
// screen-space derivative is the distance to the nearest edge in pixels: the wire.

struct Camera {
    view_proj: mat4x4<f32>,
    // xyz: unit direction towards the light (world space).
    light: vec4<f32>,
    // x: wire half-width in pixels; y: 1 = shaded, 0 = flat colour; z: 1 = wireframe on.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> camera: Camera;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // Linear RGB.
    @location(2) color: vec3<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
    @location(2) bary: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn, @builtin(vertex_index) index: u32) -> VertexOut {
    var out: VertexOut;
    out.clip = camera.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.color = v.color;
    let corner = index % 3u;
    out.bary = vec3<f32>(f32(corner == 0u), f32(corner == 1u), f32(corner == 2u));
    return out;
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    // Derivatives first, in uniform control flow.
    let fw = max(fwidth(in.bary), vec3<f32>(1e-6));
    var color = in.color;
    if camera.params.y > 0.5 {
        // Two-sided diffuse plus ambient; back faces (seen through holes) darker.
        let n = normalize(in.normal);
        let diffuse = abs(dot(n, camera.light.xyz));
        color = color * (0.25 + 0.75 * diffuse);
        if !front {
            color = color * 0.55;
        }
    }
    if camera.params.z > 0.5 {
        let d = in.bary / fw;
        let e = min(d.x, min(d.y, d.z));
        let w = camera.params.x;
        let line = 1.0 - smoothstep(w - 0.5, w + 0.5, e);
        // Fade the wire out where triangles get only a few pixels wide, so that a fine level
        // does not turn black.
        let density = max(fw.x, max(fw.y, fw.z));
        let fade = clamp((0.4 - density) / 0.25, 0.0, 1.0);
        color = mix(color, vec3<f32>(0.02, 0.02, 0.03), line * fade * 0.85);
    }
    return vec4<f32>(color, 1.0);
}
