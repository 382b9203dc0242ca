//! PLY reader: ASCII and binary (little and big endian). Reads `x y z` of the `vertex` element
//! (any numeric type), polygons of a `face` element (`vertex_indices` or `vertex_index`, any
//! integer list) and triangle strips of a `tristrips` element (-1 separates strips, the
//! orientation alternates along a strip, triangles that repeat an index are dropped). Other
//! elements and properties are skipped. Element counts are checked against the file size
//! before anything is allocated, and every list length against the bytes left.

use super::{FaceSink, Loaded, parse_err, parse_f64, parse_i64, show};
use crate::{Error, Result, TriMesh};
use glam::DVec3;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(t: &str) -> Option<Self> {
        Some(match t {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn is_int(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Clone, Debug)]
enum Kind {
    Scalar(Scalar),
    List(Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct Prop {
    name: String,
    kind: Kind,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Prop>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Ascii,
    Le,
    Be,
}

/// A cursor over the body: binary values or ASCII tokens.
struct Body<'a> {
    data: &'a [u8],
    pos: usize,
    enc: Encoding,
    path: &'a Path,
}

impl<'a> Body<'a> {
    fn left(&self) -> usize {
        self.data.len() - self.pos
    }

    fn truncated(&self) -> Error {
        parse_err(
            self.path,
            "truncated: the data ends before the header's elements do",
        )
    }

    fn token(&mut self) -> Result<&'a [u8]> {
        let d = self.data;
        while self.pos < d.len() && d[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let s = self.pos;
        while self.pos < d.len() && !d[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if s == self.pos {
            Err(self.truncated())
        } else {
            Ok(&d[s..self.pos])
        }
    }

    fn bytes<const N: usize>(&mut self) -> Result<[u8; N]> {
        let b = self
            .data
            .get(self.pos..self.pos + N)
            .ok_or_else(|| self.truncated())?;
        self.pos += N;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        if self.enc == Encoding::Be {
            a.reverse();
        }
        Ok(a)
    }

    /// Read one value as f64 (exact for every integer type).
    fn value(&mut self, s: Scalar) -> Result<f64> {
        if self.enc == Encoding::Ascii {
            let t = self.token()?;
            let v = if s.is_int() {
                parse_i64(t).map(|v| v as f64)
            } else {
                parse_f64(t)
            };
            return v.ok_or_else(|| {
                parse_err(
                    self.path,
                    format!("'{}' is not a valid {s:?} value", show(t)),
                )
            });
        }
        Ok(match s {
            Scalar::I8 => i8::from_le_bytes(self.bytes()?) as f64,
            Scalar::U8 => u8::from_le_bytes(self.bytes()?) as f64,
            Scalar::I16 => i16::from_le_bytes(self.bytes()?) as f64,
            Scalar::U16 => u16::from_le_bytes(self.bytes()?) as f64,
            Scalar::I32 => i32::from_le_bytes(self.bytes()?) as f64,
            Scalar::U32 => u32::from_le_bytes(self.bytes()?) as f64,
            Scalar::F32 => f32::from_le_bytes(self.bytes()?) as f64,
            Scalar::F64 => f64::from_le_bytes(self.bytes()?),
        })
    }

    /// Read an integer value.
    fn int(&mut self, s: Scalar) -> Result<i64> {
        if !s.is_int() {
            return Err(parse_err(
                self.path,
                "a list count or index must have an integer type",
            ));
        }
        Ok(self.value(s)? as i64)
    }

    /// Read a list length and check it against the bytes left.
    fn list_len(&mut self, count: Scalar, item: Scalar) -> Result<usize> {
        let n = self.int(count)?;
        let per = if self.enc == Encoding::Ascii {
            2
        } else {
            item.size()
        };
        if n < 0 || (n as u64).saturating_mul(per as u64) > self.left() as u64 + 1 {
            return Err(parse_err(self.path, format!("invalid list length {n}")));
        }
        Ok(n as usize)
    }

    /// Read a list of integers into `out`.
    fn int_list(&mut self, count: Scalar, item: Scalar, out: &mut Vec<i64>) -> Result<()> {
        let n = self.list_len(count, item)?;
        out.clear();
        for _ in 0..n {
            out.push(self.int(item)?);
        }
        Ok(())
    }

    fn skip(&mut self, kind: &Kind) -> Result<()> {
        match *kind {
            Kind::Scalar(s) => self.skip_scalar(s),
            Kind::List(c, i) => {
                let n = self.list_len(c, i)?;
                for _ in 0..n {
                    self.skip_scalar(i)?;
                }
                Ok(())
            }
        }
    }

    fn skip_scalar(&mut self, s: Scalar) -> Result<()> {
        if self.enc == Encoding::Ascii {
            self.token().map(|_| ())
        } else if self.left() >= s.size() {
            self.pos += s.size();
            Ok(())
        } else {
            Err(self.truncated())
        }
    }
}

fn parse_header<'a>(bytes: &'a [u8], path: &Path) -> Result<(Encoding, Vec<Element>, &'a [u8])> {
    if !bytes.starts_with(b"ply\n") && !bytes.starts_with(b"ply\r\n") {
        return Err(parse_err(
            path,
            "not a PLY file (it does not start with 'ply')",
        ));
    }
    let limit = bytes.len().min(1 << 20);
    let mut pos = 0;
    let mut enc = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let rest = &bytes[pos..limit];
        let nl = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| parse_err(path, "the PLY header has no 'end_header' line"))?;
        let raw = &rest[..nl];
        pos += nl + 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| parse_err(path, "the PLY header is not ASCII text"))?;
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        match t.as_slice() {
            [] | ["ply"] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["end_header"] => break,
            ["format", f, _] => {
                enc = Some(match *f {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Le,
                    "binary_big_endian" => Encoding::Be,
                    _ => return Err(parse_err(path, format!("unknown PLY format '{f}'"))),
                });
            }
            ["element", name, n] => {
                let count = n.parse::<u64>().map_err(|_| {
                    parse_err(path, format!("element '{name}' has an invalid count '{n}'"))
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", c, i, name] => {
                let (c, i) = match (Scalar::parse(c), Scalar::parse(i)) {
                    (Some(c), Some(i)) if c.is_int() => (c, i),
                    _ => return Err(parse_err(path, format!("bad list property '{line}'"))),
                };
                let e = elements
                    .last_mut()
                    .ok_or_else(|| parse_err(path, "a property before any element"))?;
                e.props.push(Prop {
                    name: name.to_string(),
                    kind: Kind::List(c, i),
                });
            }
            ["property", ty, name] => {
                let s = Scalar::parse(ty)
                    .ok_or_else(|| parse_err(path, format!("unknown property type '{ty}'")))?;
                let e = elements
                    .last_mut()
                    .ok_or_else(|| parse_err(path, "a property before any element"))?;
                e.props.push(Prop {
                    name: name.to_string(),
                    kind: Kind::Scalar(s),
                });
            }
            _ => {
                return Err(parse_err(
                    path,
                    format!("unexpected PLY header line '{}'", show(raw)),
                ));
            }
        }
    }
    let enc = enc.ok_or_else(|| parse_err(path, "the PLY header has no 'format' line"))?;
    Ok((enc, elements, &bytes[pos..]))
}

pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Loaded> {
    let (enc, elements, data) = parse_header(bytes, path)?;

    // Promised counts against the data size: the least bytes every element instance needs.
    let mut need: u64 = 0;
    for e in &elements {
        let per: u64 = e
            .props
            .iter()
            .map(|p| match (enc, &p.kind) {
                (Encoding::Ascii, _) => 2,
                (_, Kind::Scalar(s)) => s.size() as u64,
                (_, Kind::List(c, _)) => c.size() as u64,
            })
            .sum();
        let least = e.count.saturating_mul(per.max(1));
        need = need.saturating_add(least);
        if least > data.len() as u64 + 1 || need > data.len() as u64 + 1 {
            return Err(parse_err(
                path,
                format!(
                    "the header promises {} '{}' elements, which need at least {least} bytes, but \
                     only {} bytes of data follow the header",
                    e.count,
                    e.name,
                    data.len()
                ),
            ));
        }
    }
    let nv = elements
        .iter()
        .find(|e| e.name == "vertex")
        .map(|e| e.count as usize)
        .ok_or_else(|| parse_err(path, "the PLY header declares no 'vertex' element"))?;

    let mut body = Body {
        data,
        pos: 0,
        enc,
        path,
    };
    let mut positions: Vec<DVec3> = Vec::new();
    let mut sink = FaceSink::new(path, nv, 0);
    let mut strip_tris = 0usize;
    let mut strip_dropped = 0usize;
    let mut list: Vec<i64> = Vec::new();
    let mut seen_vertex = false;

    for e in &elements {
        match e.name.as_str() {
            "vertex" if !seen_vertex => {
                seen_vertex = true;
                let find = |n: &str| {
                    e.props
                        .iter()
                        .position(|p| p.name == n && matches!(p.kind, Kind::Scalar(_)))
                };
                let (Some(ix), Some(iy), Some(iz)) = (find("x"), find("y"), find("z")) else {
                    return Err(parse_err(path, "the vertex element lacks scalar x, y, z"));
                };
                positions.reserve_exact(e.count as usize);
                for _ in 0..e.count {
                    let mut c = [0.0f64; 3];
                    for (k, p) in e.props.iter().enumerate() {
                        match p.kind {
                            Kind::Scalar(s) if k == ix || k == iy || k == iz => {
                                let v = body.value(s)?;
                                c[if k == ix {
                                    0
                                } else if k == iy {
                                    1
                                } else {
                                    2
                                }] = v;
                            }
                            ref kind => body.skip(kind)?,
                        }
                    }
                    positions.push(DVec3::from_array(c));
                }
            }
            "face" | "tristrips" => {
                let strips = e.name == "tristrips";
                let li = e.props.iter().position(|p| {
                    (p.name == "vertex_indices" || p.name == "vertex_index")
                        && matches!(p.kind, Kind::List(..))
                });
                let Some(li) = li else {
                    return Err(parse_err(
                        path,
                        format!("the {} element has no vertex_indices list", e.name),
                    ));
                };
                if !strips {
                    sink.faces
                        .reserve(e.count.min(data.len() as u64 / 4) as usize);
                }
                for _ in 0..e.count {
                    for (k, p) in e.props.iter().enumerate() {
                        match p.kind {
                            Kind::List(c, i) if k == li => {
                                body.int_list(c, i, &mut list)?;
                                if strips {
                                    let (t, d) = push_strips(&list, &mut sink)?;
                                    strip_tris += t;
                                    strip_dropped += d;
                                } else {
                                    sink.push(&list)?;
                                }
                            }
                            ref kind => body.skip(kind)?,
                        }
                    }
                }
            }
            _ => {
                for _ in 0..e.count {
                    for p in &e.props {
                        body.skip(&p.kind)?;
                    }
                }
            }
        }
    }

    let mut notes: Vec<String> = sink.note().into_iter().collect();
    if strip_tris > 0 || strip_dropped > 0 {
        notes.push(format!(
            "read triangle strips: {strip_tris} triangles, {strip_dropped} strip-joining \
             (repeated-index) triangles dropped"
        ));
    }
    Ok(Loaded {
        mesh: TriMesh::new(positions, sink.faces),
        notes,
    })
}

/// Triangles of strips separated by -1, alternating orientation; returns (kept, dropped).
fn push_strips(list: &[i64], sink: &mut FaceSink) -> Result<(usize, usize)> {
    let (mut kept, mut dropped) = (0, 0);
    for strip in list.split(|&i| i == -1) {
        for (k, w) in strip.windows(3).enumerate() {
            let t = if k % 2 == 0 {
                [w[0], w[1], w[2]]
            } else {
                [w[1], w[0], w[2]]
            };
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                dropped += 1;
                continue;
            }
            sink.push(&t)?;
            kept += 1;
        }
    }
    Ok((kept, dropped))
}
