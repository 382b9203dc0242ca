//! The receiver (paper Sect. 8.1): start from S0, predict each finer level from the current
//! reconstruction of the coarser one, and add the details that arrived; a vertex whose detail
//! is missing stays where it was predicted.
//!
//! Packets may come in any order, twice, damaged, cut off or not at all. A packet whose checksum
//! fails, or whose contents are impossible for the header, is skipped and counted; duplicates
//! are resolved the same way whatever the order (the lowest rank wins for an id, and of two
//! different packets with one rank the smaller contents win), so the
//! output depends only on the set of packets received. The header must be intact: it holds S0.

use super::format::{Coefficient, Header, Packet, PacketFault, Stream, StreamError, slot_offsets};
use super::frame::Frame;
use super::predict::{Level, Predictor, predict};
use crate::TriMesh;
use glam::DVec3;
use std::collections::BTreeMap;

/// What the decoder should reconstruct.
#[derive(Clone, Copy, Debug)]
pub struct DecodeOptions {
    /// Level to reconstruct; `None` (the default) is the finest.
    pub level: Option<u32>,
    /// Use only the packets that start within the first ⌈fraction · N⌉ of the N coefficients in
    /// importance order (whole packets, so a little more may be used). Default 1.
    pub fraction: f64,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            level: None,
            fraction: 1.0,
        }
    }
}

/// What the decoder found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DecodeReport {
    pub level: u32,
    /// Packets and coefficients the header announces.
    pub packets_in_stream: u32,
    pub coefficients_in_stream: u32,
    /// Packets that passed their checksum and were used.
    pub packets_used: usize,
    /// Packets left out because they lie beyond `fraction`.
    pub packets_beyond_fraction: usize,
    /// Packets whose checksum failed (damaged, or from another stream).
    pub packets_corrupt: usize,
    /// Packets with a valid checksum but impossible contents.
    pub packets_invalid: usize,
    /// Packets received more than once.
    pub packets_duplicate: usize,
    /// Bytes of a last packet that was cut off (0 if none).
    pub truncated_bytes: usize,
    /// Coefficients that moved a vertex of the reconstructed levels.
    pub coefficients_applied: usize,
}

impl DecodeReport {
    /// Packets announced but neither used nor left out on purpose.
    pub fn packets_missing(&self) -> usize {
        (self.packets_in_stream as usize)
            .saturating_sub(self.packets_used + self.packets_beyond_fraction)
    }
}

/// Positions of level l from the reconstruction `coarse` of level l−1: the prediction plus,
/// for every slot whose coefficient `detail(slot)` returns, that detail in the slot's frame.
/// Shared by the sender (which fills in every coefficient) and the receiver, so both compute
/// the same numbers bit for bit.
pub(crate) fn reconstruct_level(
    predictor: Predictor,
    level: &Level,
    coarse: &[DVec3],
    steps: [f64; 3],
    slot_offset: u64,
    mut detail: impl FnMut(u64, usize, &Frame, DVec3) -> Option<[i32; 3]>,
) -> Vec<DVec3> {
    let mut p = predict(predictor, level, coarse);
    let v0 = level.vertex_count;
    let first = if predictor.interpolating() { v0 } else { 0 };
    for (v, pv) in p.iter_mut().enumerate().skip(first) {
        let frame = slot_frame(level, coarse, v);
        let slot = slot_offset + (v - first) as u64;
        if let Some(c) = detail(slot, v, &frame, *pv) {
            *pv = apply(*pv, &frame, c, steps);
        }
    }
    p
}

/// The frame of vertex v of the next level, from the coarse reconstruction.
pub(crate) fn slot_frame(level: &Level, coarse: &[DVec3], v: usize) -> Frame {
    let v0 = level.vertex_count;
    if v < v0 {
        let ring = level.ring(v);
        Frame::of_vertex(coarse[v], ring.iter().map(|&r| coarse[r as usize]))
    } else {
        let e = v - v0;
        let [a, b] = level.edges[e];
        let (c, d) = level.opposite(e);
        Frame::of_edge(
            coarse[a as usize],
            coarse[b as usize],
            coarse[c as usize],
            coarse[d as usize],
        )
    }
}

#[inline]
pub(crate) fn apply(p: DVec3, frame: &Frame, c: [i32; 3], steps: [f64; 3]) -> DVec3 {
    p + frame.to_world([
        c[0] as f64 * steps[0],
        c[1] as f64 * steps[1],
        c[2] as f64 * steps[2],
    ])
}

/// Decode a whole stream held in memory.
pub fn decode_bytes(
    bytes: &[u8],
    opts: &DecodeOptions,
) -> Result<(TriMesh, DecodeReport), StreamError> {
    let stream = Stream::parse(bytes)?;
    decode(
        &stream.header,
        stream.stream_id,
        stream.packets.iter().copied(),
        stream.trailing,
        opts,
    )
}

/// Decode from a header and whatever packets arrived, in any order.
pub fn decode<'a>(
    header: &Header,
    stream_id: u32,
    packets: impl IntoIterator<Item = &'a [u8]>,
    truncated_bytes: usize,
    opts: &DecodeOptions,
) -> Result<(TriMesh, DecodeReport), StreamError> {
    let level = opts.level.unwrap_or(header.levels);
    if level > header.levels {
        return Err(StreamError::NoSuchLevel {
            asked: level,
            levels: header.levels,
        });
    }
    if !(0.0..=1.0).contains(&opts.fraction) {
        return Err(StreamError::InvalidOption(format!(
            "--fraction {}: give a number from 0 to 1",
            opts.fraction
        )));
    }
    let mut report = DecodeReport {
        level,
        packets_in_stream: header.packets,
        coefficients_in_stream: header.coefficients,
        truncated_bytes,
        ..Default::default()
    };
    let cutoff = (opts.fraction * header.coefficients as f64 - 1e-9)
        .ceil()
        .max(0.0) as u64;
    let mut kept: BTreeMap<u32, Packet> = BTreeMap::new();
    for bytes in packets {
        match super::format::parse_packet(bytes, header, stream_id) {
            Err(PacketFault::Checksum) => report.packets_corrupt += 1,
            Err(PacketFault::Invalid) => report.packets_invalid += 1,
            Ok(p) if (p.rank as u64) >= cutoff => report.packets_beyond_fraction += 1,
            Ok(p) => match kept.get_mut(&p.rank) {
                None => {
                    kept.insert(p.rank, p);
                }
                Some(old) => {
                    report.packets_duplicate += 1;
                    if key(&p) < key(old) {
                        *old = p;
                    }
                }
            },
        }
    }
    report.packets_used = kept.len();

    // Connectivity of levels 0 … level−1 (each predicts the next) and the faces of `level`.
    let mut levels = vec![Level::new(
        header.base_grid.len(),
        header.base_faces.clone(),
    )?];
    for _ in 1..level.max(1) {
        let next = levels.last().unwrap().refine()?;
        levels.push(next);
    }
    let sizes = header.sizes();
    let offsets = slot_offsets(header.predictor, &sizes);
    let slots = offsets[level as usize] as usize;
    let mut table: Vec<Option<[i32; 3]>> = vec![None; slots];
    for p in kept.values() {
        for c in &p.coefficients {
            if let Some(t) = table.get_mut(c.id as usize)
                && t.is_none()
            {
                *t = Some(c.c);
            }
        }
    }
    report.coefficients_applied = table.iter().filter(|t| t.is_some()).count();

    let mut r = header.base_positions();
    for l in 1..=level as usize {
        r = reconstruct_level(
            header.predictor,
            &levels[l - 1],
            &r,
            header.steps(),
            offsets[l - 1],
            |slot, _, _, _| table[slot as usize],
        );
    }
    let faces = if level == 0 {
        levels.swap_remove(0).faces
    } else {
        levels.swap_remove(level as usize - 1).next_faces
    };
    Ok((TriMesh::new(r, faces), report))
}

/// Order of two different packets with the same rank (crafted streams only).
fn key(p: &Packet) -> Vec<(u32, [i32; 3])> {
    p.coefficients
        .iter()
        .map(|&Coefficient { id, c }| (id, c))
        .collect()
}
