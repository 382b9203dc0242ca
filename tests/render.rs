//! `shrinkwrap render`: the shader validates, the layouts match it, and on a device (Mesa's
//! lavapipe is enough) the pictures show the mesh and tell neighbouring patches apart.
//! GPU tests skip with a message when no adapter is found, except under CI=true.

mod common;

use glam::{DVec3, Vec3};
use shrinkwrap::TriMesh;
use shrinkwrap::render::{self, Camera, Image, PALETTE, RenderOptions, Renderer};
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::process::Command;

fn renderer() -> Option<Renderer> {
    match Renderer::new() {
        Ok(r) => Some(r),
        Err(e @ shrinkwrap::Error::NoGpuAdapter { .. }) => {
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("CI=true but {e}");
            }
            eprintln!("skipping: {e}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

fn naga_module() -> naga::Module {
    naga::front::wgsl::parse_str(render::SHADER).expect("render.wgsl parses")
}

#[test]
fn render_shader_validates_with_naga() {
    let module = naga_module();
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .expect("render.wgsl validates");
    let entries: Vec<&str> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(entries, ["vs_main", "fs_main"]);
}

#[test]
fn pod_layouts_match_the_shader_structs() {
    let module = naga_module();
    let span = |name: &str| {
        module
            .types
            .iter()
            .find_map(|(_, t)| match (&t.name, &t.inner) {
                (Some(n), naga::TypeInner::Struct { span, .. }) if n == name => Some(*span),
                _ => None,
            })
            .unwrap_or_else(|| panic!("no struct {name} in render.wgsl"))
    };
    assert_eq!(
        span("Camera") as usize,
        std::mem::size_of::<render::CameraUniform>()
    );
    // VertexIn is a vertex-attribute struct (not laid out in memory by WGSL): three vec3<f32>.
    assert_eq!(std::mem::size_of::<render::RenderVertex>(), 3 * 12);
    let vertex_in = module
        .types
        .iter()
        .find_map(|(_, t)| match (&t.name, &t.inner) {
            (Some(n), naga::TypeInner::Struct { members, .. }) if n == "VertexIn" => {
                Some(members.len())
            }
            _ => None,
        });
    assert_eq!(vertex_in, Some(3));
}

/// Edge-adjacent face pairs of a mesh.
fn edge_neighbours(mesh: &TriMesh) -> Vec<(usize, usize)> {
    let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (f, t) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            by_edge.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    by_edge
        .values()
        .flat_map(|fs| {
            fs.iter()
                .flat_map(move |&a| fs.iter().filter(move |&&b| a < b).map(move |&b| (a, b)))
        })
        .collect()
}

#[test]
fn patch_colours_differ_across_every_base_edge() {
    let mut bases = vec![
        shrinkwrap::shapes::icosahedron(),
        shrinkwrap::shapes::icosphere(2),
    ];
    if let Some(dir) = common::meshes_dir() {
        // A real input mesh has the same kind of face adjacency as a base mesh, only larger.
        bases.push(
            shrinkwrap::mesh::io::read_mesh(&dir.join("spot.obj"))
                .unwrap()
                .mesh,
        );
    }
    for base in &bases {
        let colors = render::patch_colors(base);
        assert_eq!(colors.len(), base.faces.len());
        assert!(colors.iter().all(|&c| c < PALETTE.len()));
        for (a, b) in edge_neighbours(base) {
            assert_ne!(colors[a], colors[b], "faces {a} and {b} share an edge");
        }
        // More than the four colours a planar map needs, so that the picture shows variety.
        let used: HashSet<usize> = colors.iter().copied().collect();
        assert!(used.len() >= 6, "{} colours", used.len());
    }
    // The palette itself: distinct colours, none the background.
    let distinct: HashSet<[u8; 3]> = PALETTE.iter().copied().collect();
    assert_eq!(distinct.len(), PALETTE.len());
    assert!(!distinct.contains(&render::BACKGROUND));
}

fn coverage(img: &Image) -> f64 {
    let bg = img
        .rgba
        .chunks_exact(4)
        .filter(|p| p[..3] == render::BACKGROUND)
        .count();
    1.0 - bg as f64 / (img.width * img.height) as f64
}

fn distinct_colours(img: &Image) -> usize {
    img.rgba
        .chunks_exact(4)
        .map(|p| [p[0], p[1], p[2]])
        .collect::<HashSet<_>>()
        .len()
}

#[test]
fn a_rendered_mesh_is_shaded_framed_and_not_blank() {
    let Some(r) = renderer() else { return };
    let mesh = shrinkwrap::shapes::demo_shape();
    let opts = RenderOptions {
        size: 256,
        ..Default::default()
    };
    let img = render::draw_plain(&r, &mesh, &Camera::fit(&mesh, &opts), &opts).unwrap();
    assert_eq!(
        (img.width, img.height, img.rgba.len()),
        (256, 256, 256 * 256 * 4)
    );
    let c = coverage(&img);
    assert!((0.1..0.9).contains(&c), "mesh covers {c:.3} of the frame");
    let n = distinct_colours(&img);
    assert!(
        n > 200,
        "only {n} distinct colours: no shading or wireframe?"
    );
    // Framed: the mesh reaches close to two opposite borders (6% margin each side).
    let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0, u32::MAX, 0);
    for y in 0..img.height {
        for x in 0..img.width {
            if img.pixel(x, y) != render::BACKGROUND {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        }
    }
    let extent = (x1 - x0).max(y1 - y0) as f64 / 256.0;
    assert!(extent > 0.85 && extent < 0.99, "extent {extent}");
    // Another view gives another picture of the same mesh.
    let side = RenderOptions {
        azimuth_deg: 120.0,
        elevation_deg: -10.0,
        ..opts.clone()
    };
    let img2 = render::draw_plain(&r, &mesh, &Camera::fit(&mesh, &side), &side).unwrap();
    assert_ne!(img, img2);
}

#[test]
fn neighbouring_patches_get_different_colours_in_the_picture() {
    let Some(r) = renderer() else { return };
    // A real hierarchy of an ellipsoid, levels 0..2.
    let mut opts = shrinkwrap::Options::default();
    opts.wrap.levels = 2;
    opts.skip_metrics = true;
    let result = shrinkwrap::remesh(
        shrinkwrap::shapes::ellipsoid(DVec3::new(1.4, 1.0, 0.8), 3),
        &opts,
        &shrinkwrap::kernels::CpuKernels,
        &|_, _, _| {},
    )
    .unwrap();
    let base = &result.hierarchy.levels[0];
    let level = &result.hierarchy.levels[2];
    let patch = render::patch_colors(base);
    // The colour seen at the centre of each base patch that faces the camera: the centre of
    // the middle child (3) of the middle child (3) of base face b is level-2 face 16b + 15.
    // Three views round the shape, so that most patches are seen.
    let mut seen: HashMap<usize, [u8; 3]> = HashMap::new();
    for azimuth in [30.0f32, 150.0, 270.0] {
        // Exact colours: no shading, no wire.
        let ropts = RenderOptions {
            size: 512,
            shaded: false,
            wireframe: false,
            azimuth_deg: azimuth,
            ..Default::default()
        };
        let camera = Camera::fit(level, &ropts);
        let img = render::draw_level(&r, level, 2, &patch, &camera, &ropts).unwrap();
        for b in 0..base.faces.len() {
            let f = 16 * b + 15;
            let n = level.face_normal_scaled(f).normalize().as_vec3();
            if n.dot(camera.eye_dir) < 0.4 {
                continue; // turned away (the ellipsoid is convex: facing means visible)
            }
            let c: Vec3 = level.corners(f).iter().map(|p| p.as_vec3()).sum::<Vec3>() / 3.0;
            let (x, y, _) = camera.project(c);
            let px = img.pixel(x as u32, y as u32);
            assert_eq!(px, PALETTE[patch[b]], "base patch {b} at pixel ({x}, {y})");
            seen.insert(b, px);
        }
    }
    let mut pairs = 0;
    for (a, b) in edge_neighbours(base) {
        if let (Some(ca), Some(cb)) = (seen.get(&a), seen.get(&b)) {
            assert_ne!(ca, cb, "neighbouring patches {a} and {b} look the same");
            pairs += 1;
        }
    }
    assert!(
        pairs >= 8,
        "only {pairs} visible neighbouring pairs checked"
    );
}

fn shrinkwrap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shrinkwrap"))
}

fn read_png(path: &Path) -> Image {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let rgba = buf[..info.buffer_size()]
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    Image {
        width: info.width,
        height: info.height,
        rgba,
    }
}

#[test]
fn render_command_draws_meshes_hierarchies_and_sheets() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo");
    let status = shrinkwrap()
        .args(["demo", "--levels", "2", "--quiet", "--out"])
        .arg(&demo)
        .status()
        .unwrap();
    assert!(status.success());
    let probe = shrinkwrap()
        .arg("render")
        .arg(demo.join("input.obj"))
        .arg("-o")
        .arg(dir.path().join("input.png"))
        .args(["--size", "128", "--quiet"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&probe.stderr);
    if !probe.status.success() && stderr.contains("adapter found") {
        assert_ne!(std::env::var("CI").as_deref(), Ok("true"), "{stderr}");
        eprintln!("skipping: {stderr}");
        return;
    }
    assert!(probe.status.success(), "{stderr}");
    let input = read_png(&dir.path().join("input.png"));
    assert_eq!((input.width, input.height), (128, 128));
    assert!(coverage(&input) > 0.1);

    // A hierarchy folder (here the demo folder, which holds hierarchy/): the finest level.
    let level = dir.path().join("level.png");
    let o = shrinkwrap()
        .arg("render")
        .arg(&demo)
        .arg("-o")
        .arg(&level)
        .args(["--size", "160", "--view", "-40,30", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = read_png(&level);
    assert_eq!((img.width, img.height), (160, 160));
    assert!(distinct_colours(&img) > 200);

    // The sheet: input, base, S1 and S2, with a caption strip below.
    let sheet = dir.path().join("sheet.png");
    let o = shrinkwrap()
        .arg("render")
        .arg(demo.join("hierarchy"))
        .arg("-o")
        .arg(&sheet)
        .args(["--size", "200", "--sheet", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = read_png(&sheet);
    assert_eq!(img.width, 4 * 200);
    assert!(img.height > 200 && img.height < 260, "{}", img.height);
    for panel in 0..4 {
        let mut covered = 0;
        for y in 0..200 {
            for x in panel * 200..(panel + 1) * 200 {
                covered += usize::from(img.pixel(x, y) != render::BACKGROUND);
            }
        }
        assert!(covered > 4000, "panel {panel} is (nearly) empty");
        // Its caption: dark text pixels in the strip below the panel.
        let text = (200..img.height)
            .flat_map(|y| (panel * 200..(panel + 1) * 200).map(move |x| (x, y)))
            .filter(|&(x, y)| img.pixel(x, y)[0] < 100)
            .count();
        assert!(text > 50, "panel {panel} has no caption");
    }

    // Errors: a sheet of a single mesh, a bad view, a non-PNG output; nothing written.
    for (args, want) in [
        (vec!["--sheet"], "needs a hierarchy folder"),
        (vec!["--view", "north"], "AZIMUTH,ELEVATION"),
    ] {
        let out = dir.path().join("bad.png");
        let o = shrinkwrap()
            .arg("render")
            .arg(demo.join("input.obj"))
            .arg("-o")
            .arg(&out)
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&o.stderr).contains(want));
        assert!(!out.exists());
    }
    let o = shrinkwrap()
        .arg("render")
        .arg(dir.path())
        .arg("-o")
        .arg(dir.path().join("x.png"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no level_0.obj"));
}
