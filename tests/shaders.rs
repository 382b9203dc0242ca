//! Every WGSL kernel, exactly as the GPU backend loads it, parsed and validated by naga (no
//! device needed); and the WGSL struct layouts against the Rust Pod structs they mirror.

use shrinkwrap::gpu::{Chunk, Stage, shader_source};
use shrinkwrap::kernels::{BvhNode, ProjectRay, RelaxParams, SurfacePoint};

fn parse_and_validate(stage: Stage) -> (naga::Module, String) {
    let src = shader_source(stage);
    let module = naga::front::wgsl::parse_str(&src)
        .unwrap_or_else(|e| panic!("{}: {}", stage.name(), e.emit_to_string(&src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{}: {}", stage.name(), e.emit_to_string(&src)));
    (module, src)
}

#[test]
fn every_shader_parses_and_validates() {
    for stage in Stage::ALL {
        let (module, _) = parse_and_validate(stage);
        let entries: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        let want: &[&str] = match stage {
            Stage::Relax => &["relax", "density_main"],
            _ => &["main"],
        };
        assert_eq!(entries, want, "{}: entry points", stage.name());
    }
}

/// Every `.wgsl` file in shaders/ is part of some loaded shader, so none escapes validation.
#[test]
fn every_wgsl_file_is_loaded() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    // The compute stages, and the render pipeline of `shrinkwrap render` (validated with naga
    // in tests/render.rs).
    let mut loaded: Vec<String> = Stage::ALL.iter().map(|&s| shader_source(s)).collect();
    loaded.push(shrinkwrap::render::SHADER.to_string());
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        n += 1;
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            loaded.iter().any(|l| l.contains(&text)),
            "{} is not part of any loaded shader",
            path.display()
        );
    }
    assert_eq!(
        n, 6,
        "shaders/ holds common, bvh, relax, sphere_eval, project, render"
    );
}

fn wgsl_size(module: &naga::Module, name: &str) -> u32 {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, _) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("struct {name} not declared"));
    layouter[handle].size
}

#[test]
fn wgsl_structs_have_the_rust_sizes() {
    let (relax, _) = parse_and_validate(Stage::Relax);
    let (sphere, _) = parse_and_validate(Stage::SphereEval);
    let (project, _) = parse_and_validate(Stage::Project);
    let cases = [
        (&relax, "RelaxParams", size_of::<RelaxParams>()),
        (&relax, "Chunk", size_of::<Chunk>()),
        (&sphere, "SurfacePoint", size_of::<SurfacePoint>()),
        (&sphere, "BvhNode", size_of::<BvhNode>()),
        (&sphere, "Chunk", size_of::<Chunk>()),
        (&project, "ProjectRay", size_of::<ProjectRay>()),
        (&project, "SurfacePoint", size_of::<SurfacePoint>()),
        (&project, "BvhNode", size_of::<BvhNode>()),
    ];
    for (module, name, rust) in cases {
        assert_eq!(
            wgsl_size(module, name) as usize,
            rust,
            "{name}: WGSL vs Rust"
        );
    }
}

fn wgsl_f32(module: &naga::Module, name: &str) -> f32 {
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("const {name} not declared"));
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::F32(x)) => x,
        ref e => panic!("const {name} is {e:?}, not an f32 literal"),
    }
}

/// The float constants of the shaders are, bit for bit, the Rust constants and literals of
/// the CPU references (WGSL holds them as hex floats, so no decimal rounding can differ).
#[test]
fn wgsl_constants_are_the_rust_constants() {
    let (relax, _) = parse_and_validate(Stage::Relax);
    let (sphere, _) = parse_and_validate(Stage::SphereEval);
    let (project, _) = parse_and_validate(Stage::Project);
    let cases = [
        // relax.rs: `0.866_025_4 * e.length()`
        (wgsl_f32(&relax, "HALF_SQRT3"), 0.866_025_4f32),
        // bvh.rs, `safe_inverse`: 1e-30 and 1e30
        (wgsl_f32(&sphere, "TINY"), 1e-30f32),
        (wgsl_f32(&sphere, "HUGE"), 1e30f32),
        (wgsl_f32(&project, "TINY"), 1e-30f32),
        (wgsl_f32(&project, "HUGE"), 1e30f32),
        (
            wgsl_f32(&project, "EDGE_EPS"),
            shrinkwrap::kernels::project::EDGE_EPS,
        ),
        (
            wgsl_f32(&sphere, "HINT_MARGIN"),
            shrinkwrap::kernels::sphere_eval::HINT_MARGIN,
        ),
    ];
    for (wgsl, rust) in cases {
        assert_eq!(
            wgsl.to_bits(),
            rust.to_bits(),
            "WGSL {wgsl:e} vs Rust {rust:e}"
        );
    }
}
