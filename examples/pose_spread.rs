//! Pose and order spread: remesh a mesh file in random poses and numberings and print one line
//! per run. Each pose turns the mesh by a random rotation, scales it by 10^[-2, 2), moves it,
//! renumbers its vertices, shuffles its faces and rotates their corners; the shape is the
//! same, the floating-point input is not.
//!
//! `cargo run --release --example pose_spread -- MESH [POSES] [LEVELS] [OUTDIR]` (defaults 4
//! and 5). With OUTDIR, each pose's input and result are written there as `pose_K.obj` and
//! `pose_K_out.obj`, so that a pose can be looked at or run again with the binary.

use glam::{DQuat, DVec3};
use shrinkwrap::{
    Options, TriMesh,
    kernels::CpuKernels,
    mesh::io::{read_mesh, write_mesh},
};

/// splitmix64, as the binary's `--shuffle`: uniform in [0, 1).
fn unit(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn shuffle<T>(items: &mut [T], state: &mut u64) {
    for i in (1..items.len()).rev() {
        let j = ((unit(state) * (i + 1) as f64) as usize).min(i);
        items.swap(i, j);
    }
}

fn pose(mesh: &TriMesh, seed: u64) -> TriMesh {
    let mut s = seed * 104_729 + 7;
    let turn = DQuat::from_euler(
        glam::EulerRot::XYZ,
        unit(&mut s) * 6.3,
        unit(&mut s) * 6.3,
        unit(&mut s) * 6.3,
    );
    let scale = 10f64.powf(unit(&mut s) * 4.0 - 2.0);
    let shift = DVec3::new(unit(&mut s), unit(&mut s), unit(&mut s)) * scale;
    let n = mesh.positions.len();
    let mut order: Vec<usize> = (0..n).collect();
    shuffle(&mut order, &mut s);
    let mut positions = vec![DVec3::ZERO; n];
    for (i, &j) in order.iter().enumerate() {
        positions[j] = turn * mesh.positions[i] * scale + shift;
    }
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| order[v as usize] as u32))
        .collect();
    shuffle(&mut faces, &mut s);
    for f in &mut faces {
        if unit(&mut s) < 0.5 {
            f.rotate_left(1);
        }
    }
    TriMesh::new(positions, faces)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        eprintln!("usage: pose_spread MESH [POSES] [LEVELS] [OUTDIR]");
        std::process::exit(2);
    };
    let count = |i: usize, default: u64| match args.get(i).map(|a| a.parse::<u64>()) {
        None => default,
        Some(Ok(n)) => n,
        Some(Err(_)) => {
            eprintln!("usage: pose_spread MESH [POSES] [LEVELS] [OUTDIR] (counts)");
            std::process::exit(2);
        }
    };
    let (poses, levels) = (count(2, 4), count(3, 5).min(10) as u32);
    let mesh = match read_mesh(std::path::Path::new(path)) {
        Ok(l) => l.mesh,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(1);
        }
    };
    let out = args.get(4).map(std::path::PathBuf::from);
    if let Some(dir) = &out
        && let Err(e) = std::fs::create_dir_all(dir)
    {
        eprintln!("{}: {e}", dir.display());
        std::process::exit(1);
    }
    let write = |name: String, mesh: &TriMesh| {
        if let Some(dir) = &out
            && let Err(e) = write_mesh(&dir.join(&name), mesh)
        {
            eprintln!("{name}: {e}");
            std::process::exit(1);
        }
    };
    let mut opts = Options::default();
    opts.wrap.levels = levels;
    for seed in 0..poses {
        let t = std::time::Instant::now();
        let posed = pose(&mesh, seed);
        write(format!("pose_{seed}.obj"), &posed);
        match shrinkwrap::remesh(posed, &opts, &CpuKernels, &|_, _, _| {}) {
            Err(e) => println!("{path} pose {seed}: error: {e}"),
            Ok(r) => {
                write(format!("pose_{seed}_out.obj"), r.finest());
                let s = &r.summary;
                let d = s.distances.as_ref().expect("measured");
                let kept = s.second_opinions.iter().find(|f| f.kept);
                let second = match kept {
                    None => String::new(),
                    Some(f) => {
                        format!(
                            " ({} bases finished, {:?} kept, {:.1} s of second opinions)",
                            s.second_opinions.len(),
                            f.role,
                            s.seconds.second_opinions
                        )
                    }
                };
                println!(
                    "{path} pose {seed}: base {} {}{second} Hausdorff {:.3}% RMS {:.4}% p1 {:.1}° <5°: {} folds {} patch CV {:.3} ({:.1} s)",
                    s.base_faces,
                    s.base_strategy.name(),
                    d.hausdorff * 100.0,
                    d.rms * 100.0,
                    s.angles.p1_deg,
                    s.angles.below_5deg,
                    s.folded_edges,
                    s.patch_area_cv,
                    t.elapsed().as_secs_f64()
                );
            }
        }
    }
}
