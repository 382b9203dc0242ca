//! Wavefront OBJ reader: `v` positions and `f` faces only (`v/vt/vn` forms, negative relative
//! indices); everything else is ignored. Connectivity comes from the position indices, so UV
//! seams do not split vertices.

use super::{FaceSink, Loaded, lines, parse_err, parse_f64, parse_i64, show, tokens};
use crate::{Result, TriMesh};
use glam::DVec3;
use std::path::Path;

/// Statements of the OBJ specification (and common extensions) that carry no positions/faces.
const IGNORED: &[&str] = &[
    "vt",
    "vn",
    "vp",
    "l",
    "p",
    "o",
    "g",
    "s",
    "usemtl",
    "mtllib",
    "maplib",
    "usemap",
    "lod",
    "shadow_obj",
    "trace_obj",
    "bevel",
    "c_interp",
    "d_interp",
    "ctech",
    "stech",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "mg",
    "call",
    "csh",
];

pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Loaded> {
    let mut positions: Vec<DVec3> = Vec::with_capacity(bytes.len() / 40);
    // Polygons as resolved 0-based indices (positive ones range-checked at the end).
    let mut flat: Vec<i64> = Vec::with_capacity(bytes.len() / 10);
    let mut starts: Vec<usize> = Vec::with_capacity(bytes.len() / 30);
    let mut unknown: Vec<String> = Vec::new();

    for (ln, line) in lines(bytes) {
        let mut tok = tokens(line);
        let Some(key) = tok.next() else { continue };
        if key.starts_with(b"#") {
            continue;
        }
        match key {
            b"v" => {
                let mut c = [0.0f64; 3];
                for x in &mut c {
                    let t = tok.next().ok_or_else(|| {
                        parse_err(path, format!("line {ln}: a 'v' line needs 3 coordinates"))
                    })?;
                    *x = parse_f64(t).ok_or_else(|| {
                        parse_err(path, format!("line {ln}: '{}' is not a number", show(t)))
                    })?;
                }
                positions.push(DVec3::from_array(c));
            }
            b"f" | b"fo" => {
                starts.push(flat.len());
                for t in tok {
                    let head = t.split(|&b| b == b'/').next().unwrap_or(t);
                    let i = parse_i64(head).ok_or_else(|| {
                        parse_err(
                            path,
                            format!("line {ln}: '{}' is not a vertex index", show(t)),
                        )
                    })?;
                    let r = if i > 0 {
                        i - 1
                    } else if i < 0 {
                        let r = positions.len() as i64 + i;
                        if r < 0 {
                            return Err(parse_err(
                                path,
                                format!(
                                    "line {ln}: relative index {i} points before the first vertex \
                                     ({} vertices so far)",
                                    positions.len()
                                ),
                            ));
                        }
                        r
                    } else {
                        return Err(parse_err(
                            path,
                            format!("line {ln}: vertex index 0 (OBJ indices start at 1)"),
                        ));
                    };
                    flat.push(r);
                }
            }
            _ => {
                let known = std::str::from_utf8(key)
                    .ok()
                    .filter(|k| IGNORED.contains(k));
                if known.is_none() {
                    // Tolerate statements that look like OBJ keywords (exporter extensions).
                    let plain = key.len() <= 32
                        && key[0].is_ascii_lowercase()
                        && key
                            .iter()
                            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || *b == b'_');
                    if !plain {
                        return Err(parse_err(
                            path,
                            format!("line {ln}: '{}' is not an OBJ statement", show(key)),
                        ));
                    }
                    let k = show(key);
                    if !unknown.contains(&k) && unknown.len() < 10 {
                        unknown.push(k);
                    }
                }
            }
        }
    }

    let mut sink = FaceSink::new(path, positions.len(), starts.len() + starts.len() / 4);
    for (k, &s) in starts.iter().enumerate() {
        let e = starts.get(k + 1).copied().unwrap_or(flat.len());
        sink.push(&flat[s..e])?;
    }
    let mut notes = Vec::new();
    notes.extend(sink.note());
    if !unknown.is_empty() {
        notes.push(format!(
            "ignored unknown OBJ statements: {}",
            unknown.join(", ")
        ));
    }
    Ok(Loaded {
        mesh: TriMesh::new(positions, sink.faces),
        notes,
    })
}
