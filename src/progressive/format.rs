//! The stream layout, version 1 (paper Sect. 8.1: "send S0 first, then the detail coefficients
//! one by one, each indexed on its own, so that packets may be lost or reordered").
//!
//! A stream is a header followed by fixed-size packets; all integers little endian, bit fields
//! most significant bit first. docs/STREAM.md is the full description; in short:
//!
//! ```text
//! header   0  "SWPG"            4  version u16 (= 1)   6  predictor u8 (0 Loop, 1 Butterfly)
//!          7  bits u8           8  header length H u32 12 levels m u8   13 tangent bits u8
//!         14  packet size P u16 16 origin 3×f64       40 step q f64
//!         48  V0 u32           52  F0 u32             56 coefficients sent u32
//!         60  packets u32      64  base: V0×3 grid coordinates in bits+1 bits,
//!                                   then F0×3 vertex indices in ⌈log2 V0⌉ bits, zero-padded
//!        H−4  CRC-32 of bytes 0 … H−5 (its value is the stream id)
//! packet   0  rank r u32 of its first coefficient (0 = most important)   4  count n u16
//!          6  Exp-Golomb orders k_id, k_t, k_n (u8 each)
//!          9  first coefficient id in id_bits bits, n−1 id gaps − 1 as EG(k_id), then per
//!             coefficient zigzag(c_t1), zigzag(c_t2) as EG(k_t) and zigzag(c_n) as EG(k_n)
//!        P−4  CRC-32 of bytes 0 … P−5, started from the stream id
//! ```

use super::bits::{BitReader, BitWriter, best_order, unzigzag, zigzag};
use super::predict::Predictor;
use glam::DVec3;
use std::path::PathBuf;

pub const MAGIC: [u8; 4] = *b"SWPG";
pub const VERSION: u16 = 1;
/// Bytes of the fixed part of the header.
pub const FIXED_HEADER: usize = 64;
/// Bytes of a packet's own header (rank, count, three orders) and of its checksum.
pub const PACKET_HEAD: usize = 9;
pub const PACKET_CRC: usize = 4;
/// Smallest and largest packet sizes (one coefficient always fits in the smallest).
pub const MIN_PACKET: usize = 64;
pub const MAX_PACKET: usize = 65535;
/// Largest finest level the decoder builds, in faces.
pub const MAX_FACES: u64 = 1 << 25;
/// Largest `--bits`.
pub const MAX_BITS: u32 = 24;

/// What can be wrong with a stream or with the hierarchy to encode. A damaged header is an
/// error; a damaged packet is not (it is skipped and counted, see `decode`).
#[derive(Debug, thiserror::Error)]
pub enum StreamError {
    #[error(
        "the stream is {len} bytes, shorter than its {need}-byte header: the file is truncated; fetch it again"
    )]
    Truncated { len: usize, need: usize },
    #[error(
        "not a shrinkwrap stream (it starts with \"{found}\", expected \"SWPG\"); give a file written by `shrinkwrap encode`"
    )]
    BadMagic { found: String },
    #[error(
        "stream format version {found} is not supported (this decoder reads version {VERSION}); re-encode it with this shrinkwrap"
    )]
    UnsupportedVersion { found: u16 },
    #[error(
        "the header is damaged (checksum {found:08x}, computed {computed:08x}), so the base mesh cannot be trusted; fetch the stream again"
    )]
    HeaderChecksum { found: u32, computed: u32 },
    #[error("the header is invalid: {0}; the file was not written by `shrinkwrap encode`")]
    BadHeader(String),
    #[error("the base mesh is not a closed oriented 2-manifold: {0}")]
    BadConnectivity(String),
    #[error("{dir}: {message}")]
    Hierarchy { dir: PathBuf, message: String },
    #[error("--level {asked}: the stream has levels 0 to {levels}; give one of them")]
    NoSuchLevel { asked: u32, levels: u32 },
    #[error("invalid option: {0}")]
    InvalidOption(String),
}

/// The header: everything but the detail coefficients.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub predictor: Predictor,
    /// Quantization: the step q is the largest bounding-box side of S_m divided by 2^bits.
    pub bits: u32,
    /// The tangential components of the details use the step q·2^(bits − tangent_bits).
    pub tangent_bits: u32,
    pub levels: u32,
    pub packet_bytes: usize,
    /// The bounding box's lower corner; base vertex i sits at `origin + q·grid[i]`.
    pub origin: DVec3,
    pub step: f64,
    pub base_grid: Vec<[u32; 3]>,
    pub base_faces: Vec<[u32; 3]>,
    /// Non-zero coefficients sent, and the packets that carry them.
    pub coefficients: u32,
    pub packets: u32,
}

/// One detail coefficient: which slot it fills and its quantized (t1, t2, n) components.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Coefficient {
    pub id: u32,
    pub c: [i32; 3],
}

/// A packet that passed its checksum and parsed: it holds the coefficients ranked
/// `rank … rank + n − 1` in importance order (sorted by id, so the rank of each is not kept).
#[derive(Clone, Debug, PartialEq)]
pub struct Packet {
    pub rank: u32,
    pub coefficients: Vec<Coefficient>,
}

/// Bits needed to write values 0 … n−1 (at least 1).
pub fn bits_for(n: u64) -> u32 {
    (64 - n.saturating_sub(1).leading_zeros()).max(1)
}

/// Vertex counts V_0 … V_m and face counts F_0 … F_m of a hierarchy with a closed base.
pub fn level_sizes(v0: u64, f0: u64, levels: u32) -> Vec<(u64, u64)> {
    let mut out = vec![(v0, f0)];
    for _ in 0..levels {
        let (v, f) = *out.last().unwrap();
        out.push((v + 3 * f / 2, 4 * f));
    }
    out
}

/// Coefficient slots: level l (1 ≤ l ≤ m) owns ids `offsets[l-1] .. offsets[l]`; under Loop
/// every vertex of level l has a slot (slot = offset + vertex), under Butterfly only the new
/// ones (slot = offset + vertex − V_(l−1)).
pub fn slot_offsets(predictor: Predictor, sizes: &[(u64, u64)]) -> Vec<u64> {
    let mut offsets = vec![0u64];
    for l in 1..sizes.len() {
        let n = if predictor.interpolating() {
            sizes[l].0 - sizes[l - 1].0
        } else {
            sizes[l].0
        };
        offsets.push(offsets[l - 1] + n);
    }
    offsets
}

/// Largest |component| a valid stream carries: 2^(bits+3) steps (eight bounding boxes).
pub fn max_component(bits: u32) -> i64 {
    1i64 << (bits + 3)
}

impl Header {
    /// Steps of the (t1, t2, n) components of a detail.
    pub fn steps(&self) -> [f64; 3] {
        let t = self.step * (1u64 << (self.bits - self.tangent_bits)) as f64;
        [t, t, self.step]
    }

    pub fn sizes(&self) -> Vec<(u64, u64)> {
        level_sizes(
            self.base_grid.len() as u64,
            self.base_faces.len() as u64,
            self.levels,
        )
    }

    /// Total coefficient slots (ids run over 0 … slots−1).
    pub fn slots(&self) -> u64 {
        *slot_offsets(self.predictor, &self.sizes()).last().unwrap()
    }

    pub fn id_bits(&self) -> u32 {
        bits_for(self.slots())
    }

    /// Base vertex positions.
    pub fn base_positions(&self) -> Vec<DVec3> {
        self.base_grid
            .iter()
            .map(|g| self.origin + self.step * DVec3::new(g[0] as f64, g[1] as f64, g[2] as f64))
            .collect()
    }

    /// The header's bytes, ending in its checksum.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(FIXED_HEADER + 16 * self.base_grid.len());
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.push(match self.predictor {
            Predictor::Loop => 0,
            Predictor::Butterfly => 1,
        });
        b.push(self.bits as u8);
        b.extend_from_slice(&0u32.to_le_bytes()); // length, patched below
        b.push(self.levels as u8);
        b.push(self.tangent_bits as u8);
        b.extend_from_slice(&(self.packet_bytes as u16).to_le_bytes());
        for c in self.origin.to_array() {
            b.extend_from_slice(&c.to_le_bytes());
        }
        b.extend_from_slice(&self.step.to_le_bytes());
        for v in [
            self.base_grid.len() as u32,
            self.base_faces.len() as u32,
            self.coefficients,
            self.packets,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        debug_assert_eq!(b.len(), FIXED_HEADER);
        let mut w = BitWriter::new();
        for g in &self.base_grid {
            for &c in g {
                w.put(c as u64, self.bits + 1);
            }
        }
        let ib = bits_for(self.base_grid.len() as u64);
        for f in &self.base_faces {
            for &v in f {
                w.put(v as u64, ib);
            }
        }
        b.extend_from_slice(&w.finish());
        let len = (b.len() + 4) as u32;
        b[8..12].copy_from_slice(&len.to_le_bytes());
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Parse and check a header at the start of `bytes`; returns it, its length and the stream
    /// id (its checksum).
    pub fn parse(bytes: &[u8]) -> Result<(Header, usize, u32), StreamError> {
        if bytes.len() < 8 {
            return Err(StreamError::Truncated {
                len: bytes.len(),
                need: FIXED_HEADER + 4,
            });
        }
        if bytes[..4] != MAGIC {
            return Err(StreamError::BadMagic {
                found: bytes[..4].escape_ascii().to_string(),
            });
        }
        let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]);
        let version = u16_at(4);
        if version != VERSION {
            return Err(StreamError::UnsupportedVersion { found: version });
        }
        if bytes.len() < FIXED_HEADER + 4 {
            return Err(StreamError::Truncated {
                len: bytes.len(),
                need: FIXED_HEADER + 4,
            });
        }
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let f64_at = |o: usize| f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
        let len = u32_at(8) as usize;
        if len < FIXED_HEADER + 4 {
            return Err(StreamError::BadHeader(format!(
                "header length {len} is below the fixed {} bytes",
                FIXED_HEADER + 4
            )));
        }
        if len > bytes.len() {
            return Err(StreamError::Truncated {
                len: bytes.len(),
                need: len,
            });
        }
        let found = u32_at(len - 4);
        let computed = crc32fast::hash(&bytes[..len - 4]);
        if found != computed {
            return Err(StreamError::HeaderChecksum { found, computed });
        }
        let bad = |m: String| Err(StreamError::BadHeader(m));
        let predictor = match bytes[6] {
            0 => Predictor::Loop,
            1 => Predictor::Butterfly,
            p => return bad(format!("unknown predictor {p}")),
        };
        let bits = bytes[7] as u32;
        if !(1..=MAX_BITS).contains(&bits) {
            return bad(format!("quantization bits {bits} outside 1..={MAX_BITS}"));
        }
        let levels = bytes[12] as u32;
        let tangent_bits = bytes[13] as u32;
        if !(1..=bits).contains(&tangent_bits) {
            return bad(format!("tangent bits {tangent_bits} outside 1..={bits}"));
        }
        let packet_bytes = u16_at(14) as usize;
        if packet_bytes < MIN_PACKET {
            return bad(format!(
                "packet size {packet_bytes} below the minimum {MIN_PACKET}"
            ));
        }
        let origin = DVec3::new(f64_at(16), f64_at(24), f64_at(32));
        let step = f64_at(40);
        if !(origin.is_finite() && origin.abs().max_element() < 1e30) {
            return bad(format!("origin {origin} is not a finite position"));
        }
        if !(step.is_finite() && step > 0.0 && step < 1e30) {
            return bad(format!(
                "quantization step {step} is not positive and finite"
            ));
        }
        let (v0, f0) = (u32_at(48) as u64, u32_at(52) as u64);
        let (coefficients, packets) = (u32_at(56), u32_at(60));
        if v0 < 4 || f0 < 4 || f0 % 2 != 0 {
            return bad(format!("{v0} base vertices and {f0} base faces"));
        }
        if levels > 12 || (f0 << (2 * levels)) > MAX_FACES {
            return bad(format!(
                "{f0} base faces at {levels} levels exceed this decoder's limit of {MAX_FACES} faces"
            ));
        }
        let ib = bits_for(v0) as u64;
        let block = v0 * 3 * (bits as u64 + 1) + f0 * 3 * ib;
        let expect = FIXED_HEADER as u64 + block.div_ceil(8) + 4;
        if expect != len as u64 {
            return bad(format!(
                "header length {len} does not match its {v0} base vertices and {f0} faces ({expect} bytes)"
            ));
        }
        let mut r = BitReader::new(&bytes[FIXED_HEADER..len - 4]);
        let mut base_grid = Vec::with_capacity(v0 as usize);
        for _ in 0..v0 {
            let mut g = [0u32; 3];
            for c in &mut g {
                *c = r
                    .get(bits + 1)
                    .ok_or_else(|| StreamError::BadHeader("base cut short".into()))?
                    as u32;
            }
            base_grid.push(g);
        }
        let mut base_faces = Vec::with_capacity(f0 as usize);
        for _ in 0..f0 {
            let mut f = [0u32; 3];
            for v in &mut f {
                *v = r
                    .get(ib as u32)
                    .ok_or_else(|| StreamError::BadHeader("base cut short".into()))?
                    as u32;
            }
            base_faces.push(f);
        }
        let header = Header {
            predictor,
            bits,
            tangent_bits,
            levels,
            packet_bytes,
            origin,
            step,
            base_grid,
            base_faces,
            coefficients,
            packets,
        };
        if coefficients as u64 > header.slots() || packets > coefficients {
            return bad(format!(
                "{coefficients} coefficients in {packets} packets for {} slots",
                header.slots()
            ));
        }
        Ok((header, len, computed))
    }
}

/// A stream split into its header and its packets (each exactly `packet_bytes` long, not yet
/// checked); `trailing` counts the bytes of a cut-off last packet.
#[derive(Clone, Debug)]
pub struct Stream<'a> {
    pub header: Header,
    pub stream_id: u32,
    pub packets: Vec<&'a [u8]>,
    pub trailing: usize,
}

impl<'a> Stream<'a> {
    /// Split `bytes` into header and packets. Only the header is checked here.
    pub fn parse(bytes: &'a [u8]) -> Result<Stream<'a>, StreamError> {
        let (header, len, stream_id) = Header::parse(bytes)?;
        let body = &bytes[len..];
        let chunks = body.chunks_exact(header.packet_bytes);
        let trailing = chunks.remainder().len();
        Ok(Stream {
            header,
            stream_id,
            packets: chunks.collect(),
            trailing,
        })
    }
}

/// Packet-level Exp-Golomb orders and the payload size in bits of a set of coefficients
/// sorted by id.
pub fn packet_cost(coeffs: &[Coefficient], id_bits: u32) -> ([u32; 3], usize) {
    let gaps = coeffs.windows(2).map(|w| (w[1].id - w[0].id - 1) as u64);
    let tang = coeffs
        .iter()
        .flat_map(|c| [zigzag(c.c[0] as i64), zigzag(c.c[1] as i64)]);
    let norm = coeffs.iter().map(|c| zigzag(c.c[2] as i64));
    let (k_id, b_id) = best_order(gaps, 31);
    let (k_t, b_t) = best_order(tang, 31);
    let (k_n, b_n) = best_order(norm, 31);
    ([k_id, k_t, k_n], id_bits as usize + b_id + b_t + b_n)
}

/// Payload bits a packet of `packet_bytes` holds.
pub fn payload_bits(packet_bytes: usize) -> usize {
    (packet_bytes - PACKET_HEAD - PACKET_CRC) * 8
}

/// Write one packet (coefficients sorted by id, known to fit).
pub fn write_packet(
    rank: u32,
    coeffs: &[Coefficient],
    id_bits: u32,
    packet_bytes: usize,
    stream_id: u32,
) -> Vec<u8> {
    let (ks, bits) = packet_cost(coeffs, id_bits);
    debug_assert!(bits <= payload_bits(packet_bytes));
    let mut b = Vec::with_capacity(packet_bytes);
    b.extend_from_slice(&rank.to_le_bytes());
    b.extend_from_slice(&(coeffs.len() as u16).to_le_bytes());
    b.extend(ks.iter().map(|&k| k as u8));
    let mut w = BitWriter::new();
    w.put(coeffs[0].id as u64, id_bits);
    for p in coeffs.windows(2) {
        w.put_eg((p[1].id - p[0].id - 1) as u64, ks[0]);
    }
    for c in coeffs {
        w.put_eg(zigzag(c.c[0] as i64), ks[1]);
        w.put_eg(zigzag(c.c[1] as i64), ks[1]);
        w.put_eg(zigzag(c.c[2] as i64), ks[2]);
    }
    b.extend_from_slice(&w.finish());
    b.resize(packet_bytes - PACKET_CRC, 0);
    let mut h = crc32fast::Hasher::new_with_initial(stream_id);
    h.update(&b);
    b.extend_from_slice(&h.finalize().to_le_bytes());
    b
}

/// Why a packet was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacketFault {
    /// The checksum does not match (damaged, or from another stream).
    Checksum,
    /// The checksum matches but the contents are impossible for this header.
    Invalid,
}

/// Check and parse one packet of exactly `header.packet_bytes` bytes.
pub fn parse_packet(bytes: &[u8], header: &Header, stream_id: u32) -> Result<Packet, PacketFault> {
    if bytes.len() != header.packet_bytes {
        return Err(PacketFault::Invalid);
    }
    let (body, crc) = bytes.split_at(bytes.len() - PACKET_CRC);
    let mut h = crc32fast::Hasher::new_with_initial(stream_id);
    h.update(body);
    if h.finalize().to_le_bytes() != crc {
        return Err(PacketFault::Checksum);
    }
    let rank = u32::from_le_bytes(body[0..4].try_into().unwrap());
    let n = u16::from_le_bytes([body[4], body[5]]) as usize;
    let ks = [body[6] as u32, body[7] as u32, body[8] as u32];
    let slots = header.slots();
    let id_bits = header.id_bits();
    let limit = max_component(header.bits);
    let max_code = header.bits + 5;
    if n == 0 || rank as u64 + n as u64 > header.coefficients as u64 || ks.iter().any(|&k| k > 31) {
        return Err(PacketFault::Invalid);
    }
    let mut r = BitReader::new(&body[PACKET_HEAD..]);
    let mut ids = Vec::with_capacity(n.min(payload_bits(header.packet_bytes)));
    let mut id = r.get(id_bits).ok_or(PacketFault::Invalid)?;
    ids.push(id);
    for _ in 1..n {
        let gap = r.get_eg(ks[0], 40).ok_or(PacketFault::Invalid)?;
        id = id + gap + 1;
        if id >= slots {
            return Err(PacketFault::Invalid);
        }
        ids.push(id);
    }
    if ids[0] >= slots {
        return Err(PacketFault::Invalid);
    }
    let mut coefficients = Vec::with_capacity(ids.len());
    for id in ids {
        let mut c = [0i32; 3];
        for (j, v) in c.iter_mut().enumerate() {
            let k = if j < 2 { ks[1] } else { ks[2] };
            let z = unzigzag(r.get_eg(k, max_code).ok_or(PacketFault::Invalid)?);
            if z.abs() > limit {
                return Err(PacketFault::Invalid);
            }
            *v = z as i32;
        }
        coefficients.push(Coefficient { id: id as u32, c });
    }
    Ok(Packet { rank, coefficients })
}
