//! Shapes built to find where the method breaks: a long coiled tube, thin plates, a needle, a
//! ball with narrow spikes and a bumpy sphere, each closed and genus 0. Written as OBJ files
//! into DIR, for `shrinkwrap batch DIR OUT` (README "Results", stress shapes).
//!
//! `cargo run --release --example stress_shapes -- DIR`

use glam::DVec3;
use shrinkwrap::{TriMesh, mesh::io::write_mesh, shapes};

/// The unit sphere pushed out into `dirs.len()` narrow spikes (height 2, angular width 0.06
/// rad) around the given directions.
fn spiky(dirs: &[DVec3]) -> TriMesh {
    let mut m = shapes::icosphere(6);
    for p in &mut m.positions {
        let r: f64 = 1.0
            + dirs
                .iter()
                .map(|d| {
                    let ang = p.dot(*d).clamp(-1.0, 1.0).acos();
                    2.0 * (-(ang / 0.06).powi(2)).exp()
                })
                .sum::<f64>();
        *p *= r;
    }
    m
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .ok_or("usage: stress_shapes DIR (the folder the OBJ files are written to)")?;
    let dir = std::path::Path::new(&dir);
    std::fs::create_dir_all(dir)?;
    let mut bumpy = shapes::icosphere(5);
    for p in &mut bumpy.positions {
        *p *= 1.0 + 0.3 * (7.0 * p.x).sin() * (5.0 * p.y).cos();
    }
    let cases = [
        ("coil", shapes::coil(3.0, 24, 380)),
        (
            "plate-2pct",
            shapes::ellipsoid(DVec3::new(1.0, 1.0, 0.02), 4),
        ),
        (
            "plate-0.2pct",
            shapes::ellipsoid(DVec3::new(1.0, 1.0, 0.002), 4),
        ),
        ("needle", shapes::ellipsoid(DVec3::new(50.0, 1.0, 1.0), 4)),
        ("spiky", spiky(&shapes::icosahedron().positions)),
        ("bumpy", bumpy),
    ];
    for (name, mesh) in cases {
        let path = dir.join(format!("{name}.obj"));
        write_mesh(&path, &mesh)?;
        println!(
            "{}: {} vertices, {} faces",
            path.display(),
            mesh.positions.len(),
            mesh.faces.len()
        );
    }
    Ok(())
}
