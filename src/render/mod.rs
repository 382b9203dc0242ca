//! Offscreen pictures of meshes and hierarchies, through wgpu (any adapter; Mesa's lavapipe
//! is enough): flat shading, the wireframe overlaid, an orthographic camera framed on the
//! mesh. Faces of a hierarchy level are coloured by their base patch (face f of level k lies in
//! base patch f >> 2k, README "Nesting"), with a greedy colouring of the base mesh that gives
//! neighbouring patches different colours. [`sheet()`] puts several pictures side by side with
//! captions, like the paper's figures 6 to 8.
//!
//! Stages: [`Camera::fit`] (framing), [`vertices`] (the non-indexed vertex buffer),
//! [`gpu::Renderer::draw`] (the render pass, shaders/render.wgsl), [`mod@sheet`] and [`write_png`].

pub mod colors;
pub mod gpu;
pub mod hierarchy;
pub mod sheet;

pub use colors::{PALETTE, patch_colors};
pub use gpu::Renderer;
pub use hierarchy::HierarchyFiles;
pub use sheet::{Panel, sheet, write_png};

use crate::TriMesh;
use glam::{Mat4, Vec3, Vec4};

/// The WGSL source of the render pipeline.
pub const SHADER: &str = include_str!("../../shaders/render.wgsl");

/// One corner of one face in the vertex buffer. Mirrors `struct VertexIn` in
/// shaders/render.wgsl (three `vec3<f32>` vertex attributes, 36 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RenderVertex {
    pub position: [f32; 3],
    /// The face's unit normal.
    pub normal: [f32; 3],
    /// Linear RGB.
    pub color: [f32; 3],
}

/// The uniform block. Mirrors `struct Camera` in shaders/render.wgsl (96 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct CameraUniform {
    pub view_proj: [[f32; 4]; 4],
    /// xyz: unit direction towards the light.
    pub light: [f32; 4],
    /// x: wire half-width in pixels; y: shaded (1) or flat (0); z: wireframe on (1).
    pub params: [f32; 4],
}

/// How to draw a picture.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Width and height of the (square) picture in pixels. Default 1024.
    pub size: u32,
    /// Degrees around the up (y) axis; 0 looks along -z. Default 30.
    pub azimuth_deg: f32,
    /// Degrees above the horizontal plane, clamped to ±89. Default 20.
    pub elevation_deg: f32,
    /// Diffuse shading; off gives each face its exact colour. Default true.
    pub shaded: bool,
    /// Draw the edges. Default true.
    pub wireframe: bool,
    /// Wire half-width in pixels. Default: size / 1024, at least 0.6.
    pub wire_width: Option<f32>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            size: 1024,
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
            shaded: true,
            wireframe: true,
            wire_width: None,
        }
    }
}

/// Background colour of every picture (sRGB bytes); no mesh colour equals it.
pub const BACKGROUND: [u8; 3] = [255, 255, 255];

/// Colour of a mesh drawn without patches (sRGB bytes).
pub const PLAIN: [u8; 3] = [190, 196, 206];

/// An RGBA8 picture, rows top to bottom, sRGB.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

impl Image {
    /// A picture filled with one colour.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let px = [rgb[0], rgb[1], rgb[2], 255];
        Self {
            width,
            height,
            rgba: px.repeat((width * height) as usize),
        }
    }
    /// The colour at pixel (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 4 * (y as usize * self.width as usize + x as usize);
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2]]
    }
}

/// An orthographic camera framed on a mesh.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub view_proj: Mat4,
    /// Unit direction from the mesh towards the camera.
    pub eye_dir: Vec3,
    pub size: u32,
}

impl Camera {
    /// Look at `mesh` from the direction of `opts` and fit its projection into the square
    /// picture with a small margin.
    pub fn fit(mesh: &TriMesh, opts: &RenderOptions) -> Self {
        let az = opts.azimuth_deg.to_radians();
        let el = opts.elevation_deg.clamp(-89.0, 89.0).to_radians();
        let eye_dir = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        let (lo, hi) = mesh.bounds();
        let (lo, hi) = (lo.as_vec3(), hi.as_vec3());
        let centre = 0.5 * (lo + hi);
        let radius = (0.5 * (hi - lo).length()).max(1e-12);
        let view =
            glam::camera::rh::view::look_at_mat4(centre + eye_dir * 2.0 * radius, centre, Vec3::Y);
        let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in &mesh.positions {
            let q = view.transform_point3(p.as_vec3());
            min = min.min(q);
            max = max.max(q);
        }
        if mesh.positions.is_empty() {
            (min, max) = (Vec3::splat(-1.0), Vec3::splat(1.0));
        }
        let c = 0.5 * (min + max);
        let half = (0.5 * (max.x - min.x).max(max.y - min.y) * 1.06).max(1e-12);
        let depth_margin = 0.02 * radius;
        let proj = glam::camera::rh::proj::directx::orthographic(
            c.x - half,
            c.x + half,
            c.y - half,
            c.y + half,
            -max.z - depth_margin,
            -min.z + depth_margin,
        );
        Self {
            view_proj: proj * view,
            eye_dir,
            size: opts.size,
        }
    }

    /// Pixel coordinates (x right, y down) and depth in [0, 1] of a point.
    pub fn project(&self, p: Vec3) -> (f32, f32, f32) {
        let q = self.view_proj * p.extend(1.0);
        let s = self.size as f32;
        ((q.x * 0.5 + 0.5) * s, (0.5 - q.y * 0.5) * s, q.z)
    }

    /// The uniform block for these options.
    pub fn uniform(&self, opts: &RenderOptions) -> CameraUniform {
        // Light from the upper left of the viewer.
        let right = Vec3::Y.cross(self.eye_dir).normalize_or(Vec3::X);
        let up = self.eye_dir.cross(right);
        let light = (self.eye_dir * 1.0 + up * 0.5 - right * 0.4).normalize();
        let wire = opts
            .wire_width
            .unwrap_or((opts.size as f32 / 1024.0).max(0.6));
        CameraUniform {
            view_proj: self.view_proj.to_cols_array_2d(),
            light: light.extend(0.0).to_array(),
            params: Vec4::new(
                wire,
                f32::from(u8::from(opts.shaded)),
                f32::from(u8::from(opts.wireframe)),
                0.0,
            )
            .to_array(),
        }
    }
}

/// sRGB byte to linear intensity.
pub fn srgb_to_linear(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The non-indexed vertex buffer of a mesh: three vertices per face (the kernel's invocation
/// order: face f writes vertices 3f..3f+3), each with the face normal and `color(f)` (sRGB).
pub fn vertices(mesh: &TriMesh, color: impl Fn(usize) -> [u8; 3]) -> Vec<RenderVertex> {
    let mut out = Vec::with_capacity(3 * mesh.faces.len());
    for f in 0..mesh.faces.len() {
        let n = mesh.face_normal_scaled(f).normalize_or_zero().as_vec3();
        let rgb = color(f).map(srgb_to_linear);
        for p in mesh.corners(f) {
            out.push(RenderVertex {
                position: p.as_vec3().to_array(),
                normal: n.to_array(),
                color: rgb,
            });
        }
    }
    out
}

/// Draw `mesh` in one colour ([`PLAIN`]), framed by `camera`.
pub fn draw_plain(
    r: &Renderer,
    mesh: &TriMesh,
    camera: &Camera,
    opts: &RenderOptions,
) -> crate::Result<Image> {
    r.draw(&vertices(mesh, |_| PLAIN), camera, opts)
}

/// Draw level `k` of a hierarchy with face f in the colour of its base patch f >> 2k;
/// `patch[b]` is base face b's index into [`PALETTE`] (from [`patch_colors`]).
pub fn draw_level(
    r: &Renderer,
    level: &TriMesh,
    k: usize,
    patch: &[usize],
    camera: &Camera,
    opts: &RenderOptions,
) -> crate::Result<Image> {
    if patch.len() << (2 * k) != level.faces.len() {
        return Err(crate::Error::InvalidOption(format!(
            "level {k} has {} faces, not {} · 4^{k} for a base of {} faces",
            level.faces.len(),
            patch.len(),
            patch.len()
        )));
    }
    r.draw(
        &vertices(level, |f| PALETTE[patch[f >> (2 * k)] % PALETTE.len()]),
        camera,
        opts,
    )
}

/// The panels of a sheet: the input mesh (when given), the base mesh S0, a middle level and
/// the finest level S_M, all seen through one camera (fitted on the input, else on S_M),
/// coloured by patch, each `opts.size` pixels square, with two-line captions (the name, then
/// the face count).
pub fn sheet_panels(
    r: &Renderer,
    files: &HierarchyFiles,
    input: Option<&TriMesh>,
    opts: &RenderOptions,
) -> crate::Result<Vec<Panel>> {
    let base = crate::mesh::io::read_mesh(&files.levels[0])?.mesh;
    let patch = patch_colors(&base);
    let m = files.finest();
    let finest = files.read_level(m, base.faces.len())?;
    let camera = Camera::fit(input.unwrap_or(&finest), opts);
    let mut panels = Vec::new();
    if let Some(input) = input {
        panels.push(Panel {
            image: draw_plain(r, input, &camera, opts)?,
            caption: format!("input\n{} faces", input.faces.len()),
        });
    }
    let mid = m.div_ceil(2);
    let mut levels = vec![0];
    if mid > 0 && mid < m {
        levels.push(mid);
    }
    if m > 0 {
        levels.push(m);
    }
    for k in levels {
        let level = match k {
            0 => base.clone(),
            k if k == m => finest.clone(),
            k => files.read_level(k, base.faces.len())?,
        };
        let name = if k == 0 {
            "base S0".to_string()
        } else {
            format!("S{k}")
        };
        panels.push(Panel {
            image: draw_level(r, &level, k, &patch, &camera, opts)?,
            caption: format!("{name}\n{} faces", level.faces.len()),
        });
    }
    Ok(panels)
}
