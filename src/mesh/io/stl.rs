//! STL reader (binary and ASCII). STL stores every triangle with its own three corners, so the
//! connectivity is made by merging exactly equal positions (-0.0 and 0.0 count as equal).
//! Binary is recognised by its exact size (84 + 50 * count bytes), ASCII by `solid`.

use super::{FaceSink, Loaded, parse_err, parse_f64, show, tokens};
use crate::{Result, TriMesh};
use glam::DVec3;
use std::collections::HashMap;
use std::path::Path;

pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Loaded> {
    let binary_size = (bytes.len() >= 84).then(|| {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        (n, 84 + 50 * n)
    });
    let mut fanned = 0;
    let corners = match binary_size {
        Some((n, size)) if size == bytes.len() as u64 => read_binary(&bytes[84..], n as usize),
        _ => {
            let start = bytes
                .iter()
                .position(|b| !b.is_ascii_whitespace())
                .unwrap_or(bytes.len());
            if bytes[start..]
                .get(..5)
                .is_some_and(|s| s.eq_ignore_ascii_case(b"solid"))
            {
                let (c, f) = read_ascii(bytes, path)?;
                fanned = f;
                c
            } else if let Some((n, size)) = binary_size {
                return Err(parse_err(
                    path,
                    format!(
                        "not ASCII STL (no 'solid'), and as binary STL the header promises {n} \
                         triangles ({size} bytes) but the file has {} bytes",
                        bytes.len()
                    ),
                ));
            } else {
                return Err(parse_err(
                    path,
                    "too short for binary STL and not ASCII STL",
                ));
            }
        }
    };

    // Merge exactly equal positions.
    let mut map: HashMap<[u64; 3], u32> = HashMap::with_capacity(corners.len() / 2 + 1);
    let mut positions = Vec::with_capacity(corners.len() / 2 + 1);
    let mut idx = Vec::with_capacity(corners.len());
    for p in &corners {
        let key = [
            (p.x + 0.0).to_bits(),
            (p.y + 0.0).to_bits(),
            (p.z + 0.0).to_bits(),
        ];
        let i = *map.entry(key).or_insert_with(|| {
            positions.push(*p);
            (positions.len() - 1) as u32
        });
        idx.push(i as i64);
    }
    let mut sink = FaceSink::new(path, positions.len(), corners.len() / 3);
    for tri in idx.chunks_exact(3) {
        sink.push(tri)?;
    }
    let mut notes = vec![format!(
        "STL has no shared vertices: merged {} triangle corners into {} vertices by exact position",
        corners.len(),
        positions.len()
    )];
    if fanned > 0 {
        notes.push(format!(
            "{fanned} STL facets with more than 3 corners were fan-triangulated"
        ));
    }
    Ok(Loaded {
        mesh: TriMesh::new(positions, sink.faces),
        notes,
    })
}

fn read_binary(data: &[u8], n: usize) -> Vec<DVec3> {
    let mut out = Vec::with_capacity(n * 3);
    for rec in data.chunks_exact(50).take(n) {
        for k in 0..3 {
            let o = 12 + 12 * k;
            let f = |j: usize| {
                let b = &rec[o + 4 * j..o + 4 * j + 4];
                f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64
            };
            out.push(DVec3::new(f(0), f(1), f(2)));
        }
    }
    out
}

fn read_ascii(bytes: &[u8], path: &Path) -> Result<(Vec<DVec3>, usize)> {
    let mut out = Vec::with_capacity(bytes.len() / 80);
    let mut loop_pts: Vec<DVec3> = Vec::new();
    let mut in_loop = false;
    let mut ended = false;
    let mut fanned = 0usize;
    for (ln, line) in super::lines(bytes) {
        let mut t = tokens(line);
        let Some(key) = t.next() else { continue };
        let key = key.to_ascii_lowercase();
        match key.as_slice() {
            b"solid" => {} // the rest of the line is a name
            b"endsolid" => ended = true,
            b"facet" | b"endfacet" => {
                if in_loop {
                    return Err(parse_err(
                        path,
                        format!("line {ln}: 'outer loop' not closed"),
                    ));
                }
            }
            b"outer" => {
                if in_loop {
                    return Err(parse_err(path, format!("line {ln}: nested 'outer loop'")));
                }
                in_loop = true;
                loop_pts.clear();
            }
            b"vertex" => {
                if !in_loop {
                    return Err(parse_err(
                        path,
                        format!("line {ln}: 'vertex' outside a loop"),
                    ));
                }
                let mut c = [0.0; 3];
                for x in &mut c {
                    let tk = t.next().ok_or_else(|| {
                        parse_err(path, format!("line {ln}: a vertex needs 3 coordinates"))
                    })?;
                    *x = parse_f64(tk).ok_or_else(|| {
                        parse_err(path, format!("line {ln}: '{}' is not a number", show(tk)))
                    })?;
                }
                loop_pts.push(DVec3::from_array(c));
            }
            b"endloop" => {
                if !in_loop || loop_pts.len() < 3 {
                    return Err(parse_err(
                        path,
                        format!("line {ln}: a facet loop needs at least 3 vertices"),
                    ));
                }
                in_loop = false;
                if loop_pts.len() > 3 {
                    fanned += 1;
                }
                for w in loop_pts[1..].windows(2) {
                    out.extend([loop_pts[0], w[0], w[1]]);
                }
            }
            _ => {
                return Err(parse_err(
                    path,
                    format!("line {ln}: unexpected '{}' in ASCII STL", show(&key)),
                ));
            }
        }
    }
    if in_loop {
        return Err(parse_err(
            path,
            "truncated: the last facet loop is not closed",
        ));
    }
    if !ended {
        return Err(parse_err(
            path,
            "truncated: the ASCII STL has no 'endsolid' line",
        ));
    }
    Ok((out, fanned))
}
