//! Writers: OBJ (`v x y z` with shortest round-trip f64 digits, `f a b c` 1-based) and binary
//! little-endian PLY (float32 or float64 `x y z`, `face` list uchar int).

use crate::TriMesh;
use std::io::{self, Write};

/// Write `mesh` as OBJ. Coordinates use Rust's shortest representation that round-trips f64.
pub fn write_obj<W: Write + ?Sized>(w: &mut W, mesh: &TriMesh) -> io::Result<()> {
    writeln!(
        w,
        "# shrinkwrap: {} vertices, {} faces",
        mesh.positions.len(),
        mesh.faces.len()
    )?;
    for p in &mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for f in &mesh.faces {
        writeln!(
            w,
            "f {} {} {}",
            f[0] as u64 + 1,
            f[1] as u64 + 1,
            f[2] as u64 + 1
        )?;
    }
    Ok(())
}

/// Write `mesh` as binary little-endian PLY; `double` picks float64 (exact) over float32.
pub fn write_ply<W: Write + ?Sized>(w: &mut W, mesh: &TriMesh, double: bool) -> io::Result<()> {
    let ty = if double { "double" } else { "float" };
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment written by shrinkwrap\n\
         element vertex {}\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.faces.len()
    )?;
    let mut buf = Vec::with_capacity(1 << 16);
    for p in &mesh.positions {
        for c in [p.x, p.y, p.z] {
            if double {
                buf.extend_from_slice(&c.to_le_bytes());
            } else {
                buf.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        if buf.len() >= 1 << 16 {
            w.write_all(&buf)?;
            buf.clear();
        }
    }
    for f in &mesh.faces {
        buf.push(3);
        for &i in f {
            let i = i32::try_from(i).map_err(|_| {
                io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "vertex index too large for PLY int",
                )
            })?;
            buf.extend_from_slice(&i.to_le_bytes());
        }
        if buf.len() >= 1 << 16 {
            w.write_all(&buf)?;
            buf.clear();
        }
    }
    w.write_all(&buf)
}
