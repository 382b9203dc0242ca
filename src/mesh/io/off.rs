//! ASCII OFF reader (also COFF/NOFF/STOFF variants: extra per-vertex and per-face values are
//! ignored). The header keyword is optional; `#` starts a comment. The promised counts are
//! checked against the file size before anything is allocated.

use super::{FaceSink, Loaded, lines, parse_err, parse_f64, parse_i64, show, tokens};
use crate::{Result, TriMesh};
use glam::DVec3;
use std::path::Path;

pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Loaded> {
    // Non-empty, comment-stripped lines.
    let mut it = lines(bytes).filter_map(|(ln, l)| {
        let l = match l.iter().position(|&b| b == b'#') {
            Some(p) => &l[..p],
            None => l,
        };
        tokens(l).next().is_some().then_some((ln, l))
    });

    let (ln, first) = it.next().ok_or_else(|| parse_err(path, "empty OFF file"))?;
    let mut head = tokens(first).peekable();
    let mut counts: Vec<&[u8]> = Vec::new();
    if let Some(&k) = head.peek() {
        if k.ends_with(b"OFF") {
            let prefix = &k[..k.len() - 3];
            if !prefix.iter().all(|b| b"CNST".contains(b)) {
                return Err(parse_err(
                    path,
                    format!(
                        "line {ln}: '{}' OFF variant is not supported (only 3D OFF)",
                        show(k)
                    ),
                ));
            }
            head.next();
            if head
                .peek()
                .is_some_and(|t| t.eq_ignore_ascii_case(b"BINARY"))
            {
                return Err(parse_err(
                    path,
                    "binary OFF is not supported; convert it to ASCII OFF",
                ));
            }
            counts.extend(head);
            if counts.is_empty() {
                let (_, l) = it
                    .next()
                    .ok_or_else(|| parse_err(path, "missing OFF counts line"))?;
                counts.extend(tokens(l));
            }
        } else {
            counts.extend(head);
        }
    }
    if counts.len() < 2 {
        return Err(parse_err(
            path,
            "the OFF counts line needs 'vertices faces [edges]'",
        ));
    }
    let count = |t: &[u8]| -> Result<u64> {
        parse_i64(t)
            .filter(|&n| n >= 0)
            .map(|n| n as u64)
            .ok_or_else(|| parse_err(path, format!("'{}' is not a valid OFF count", show(t))))
    };
    let (nv, nf) = (count(counts[0])?, count(counts[1])?);
    // Every vertex line has at least 6 bytes ("0 0 0\n"), every face line at least 8.
    let need = nv.saturating_mul(6).saturating_add(nf.saturating_mul(8));
    if need > bytes.len() as u64 + 1 {
        return Err(parse_err(
            path,
            format!(
                "the header promises {nv} vertices and {nf} faces, which need at least {need} bytes, \
                 but the file has only {}",
                bytes.len()
            ),
        ));
    }
    let (nv, nf) = (nv as usize, nf as usize);

    let mut positions = Vec::with_capacity(nv);
    for k in 0..nv {
        let (ln, l) = it.next().ok_or_else(|| {
            parse_err(
                path,
                format!("truncated: expected {nv} vertices, found {k}"),
            )
        })?;
        let mut c = [0.0f64; 3];
        let mut t = tokens(l);
        for x in &mut c {
            let tk = t.next().ok_or_else(|| {
                parse_err(path, format!("line {ln}: a vertex needs 3 coordinates"))
            })?;
            *x = parse_f64(tk).ok_or_else(|| {
                parse_err(path, format!("line {ln}: '{}' is not a number", show(tk)))
            })?;
        }
        positions.push(DVec3::from_array(c));
    }

    let mut sink = FaceSink::new(path, nv, nf);
    let mut idx: Vec<i64> = Vec::new();
    for k in 0..nf {
        let (ln, l) = it
            .next()
            .ok_or_else(|| parse_err(path, format!("truncated: expected {nf} faces, found {k}")))?;
        let mut t = tokens(l);
        let n = t
            .next()
            .and_then(parse_i64)
            .filter(|&n| n >= 0)
            .ok_or_else(|| {
                parse_err(
                    path,
                    format!("line {ln}: a face line starts with its corner count"),
                )
            })? as usize;
        idx.clear();
        for _ in 0..n {
            let tk = t.next().ok_or_else(|| {
                parse_err(
                    path,
                    format!("line {ln}: the face promises {n} corners but has fewer"),
                )
            })?;
            idx.push(parse_i64(tk).ok_or_else(|| {
                parse_err(
                    path,
                    format!("line {ln}: '{}' is not a vertex index", show(tk)),
                )
            })?);
        }
        sink.push(&idx)?;
    }
    let notes = sink.note().into_iter().collect();
    Ok(Loaded {
        mesh: TriMesh::new(positions, sink.faces),
        notes,
    })
}
