//! The sender (paper Sect. 8.1): S0 in the header, then the detail coefficients — actual
//! position minus predicted position — ordered by importance, in fixed-size packets.
//!
//! Where this departs from the paper's description:
//! - The levels sent are those of S_m itself: level k is S_m's first V_k vertices (which the
//!   nesting convention makes level k's vertices) with level k's faces. Shrink wrapping moves
//!   old vertices along M from one level to the next; sending those moves would cost bits
//!   without changing the surface that is finally received. So under the interpolating
//!   Butterfly every vertex carries exactly one coefficient, at the level where it appears;
//!   under Loop, which moves old vertices, every vertex of every level has one.
//! - The sender runs the receiver's loop (closed-loop prediction): each level is predicted
//!   from the *quantized* reconstruction of the coarser one, so quantization errors do not add
//!   up over the levels and the full stream reproduces S_m to within ½·√(2·q_t² + q²) per
//!   vertex (q the step of the normal component and of the base, q_t that of the tangential
//!   components).
//! - Importance: a coefficient's length times 2^(−l) at level l (its basis function's support
//!   shrinks by 2 per level), largest first; coefficients that quantize to zero are not sent.
//! - Packets are filled greedily: as many coefficients in importance order as fit, written
//!   sorted by id so that ids cost only their gaps.

use super::Hierarchy;
use super::decode::{apply, reconstruct_level};
use super::format::{
    Coefficient, Header, MAX_BITS, MAX_PACKET, MIN_PACKET, StreamError, bits_for, max_component,
    packet_cost, payload_bits, slot_offsets, write_packet,
};
use super::predict::Predictor;
use glam::DVec3;

/// Options of [`encode`], with documented defaults.
#[derive(Clone, Copy, Debug)]
pub struct EncodeOptions {
    /// The subdivision rule that predicts each level. Default Butterfly.
    pub predictor: Predictor,
    /// Quantization: step q = (largest bounding-box side of S_m) / 2^bits, for the base
    /// positions and the normal component of the details. Default 12.
    pub bits: u32,
    /// The tangential components of the details use the coarser step q·2^(bits − tangent_bits)
    /// (1 ≤ tangent_bits ≤ bits). `None` (the default) is bits − 3: measured on spot and
    /// armadillo, it makes the full stream a quarter smaller and moves no distance to the input
    /// by more than 0.01% of the diagonal, because a tangential error slides a vertex along
    /// the surface rather than off it.
    pub tangent_bits: Option<u32>,
    /// Size of every packet in bytes (64 … 65535). Default 256.
    pub packet_bytes: usize,
}

impl Default for EncodeOptions {
    fn default() -> Self {
        Self {
            predictor: Predictor::Butterfly,
            bits: 12,
            tangent_bits: None,
            packet_bytes: 256,
        }
    }
}

/// An encoded stream and what went into it.
#[derive(Clone, Debug)]
pub struct Encoded {
    pub bytes: Vec<u8>,
    pub header_bytes: usize,
    pub packets: usize,
    /// Coefficients sent (non-zero ones) and slots (all vertices that could carry one).
    pub coefficients: usize,
    pub slots: usize,
    /// Coefficients in each packet, in stream (importance) order.
    pub per_packet: Vec<usize>,
    /// The quantization steps of the (t1, t2, n) components (the base uses the last).
    pub steps: [f64; 3],
    /// What the receiver reconstructs from the full stream (positions of S_m).
    pub reconstruction: Vec<DVec3>,
}

/// Encode a hierarchy into a stream.
pub fn encode(h: &Hierarchy, opts: &EncodeOptions) -> Result<Encoded, StreamError> {
    if !(1..=MAX_BITS).contains(&opts.bits) {
        return Err(StreamError::InvalidOption(format!(
            "--bits {}: give 1 to {MAX_BITS}",
            opts.bits
        )));
    }
    if !(MIN_PACKET..=MAX_PACKET).contains(&opts.packet_bytes) {
        return Err(StreamError::InvalidOption(format!(
            "--packet-bytes {}: give {MIN_PACKET} to {MAX_PACKET}",
            opts.packet_bytes
        )));
    }
    let target = &h.finest.positions;
    let (lo, hi) = h.finest.bounds();
    let extent = (hi - lo).max_element();
    if !(extent.is_finite() && extent > 0.0) {
        return Err(StreamError::Hierarchy {
            dir: h.source.clone(),
            message: format!("the finest level's bounding box has no extent ({extent})"),
        });
    }
    let tangent_bits = opts
        .tangent_bits
        .unwrap_or(opts.bits.saturating_sub(3).max(1));
    if !(1..=opts.bits).contains(&tangent_bits) {
        return Err(StreamError::InvalidOption(format!(
            "--tangent-bits {tangent_bits}: give 1 to --bits ({})",
            opts.bits
        )));
    }
    let step = extent / (1u64 << opts.bits) as f64;
    let top = 1u32 << opts.bits;
    let v0 = h.levels[0].vertex_count;
    let base_grid: Vec<[u32; 3]> = target[..v0]
        .iter()
        .map(|&p| {
            let g = ((p - lo) / step).round();
            [g.x, g.y, g.z].map(|c| (c.max(0.0) as u32).min(top))
        })
        .collect();
    let mut header = Header {
        predictor: opts.predictor,
        bits: opts.bits,
        tangent_bits,
        levels: h.levels.len() as u32,
        packet_bytes: opts.packet_bytes,
        origin: lo,
        step,
        base_grid,
        base_faces: h.levels[0].faces.clone(),
        coefficients: 0,
        packets: 0,
    };

    // Closed loop: what the receiver will have, level by level, with every coefficient.
    let sizes = header.sizes();
    let offsets = slot_offsets(opts.predictor, &sizes);
    let limit = max_component(opts.bits) as f64;
    let steps = header.steps();
    let mut coeffs: Vec<(f64, Coefficient)> = Vec::new();
    let mut r = header.base_positions();
    for (l, level) in h.levels.iter().enumerate() {
        let weight = 0.5f64.powf(0.5 * (l as f64 + 1.0));
        r = reconstruct_level(
            opts.predictor,
            level,
            &r,
            steps,
            offsets[l],
            |slot, v, frame, predicted| {
                let local = frame.to_local(target[v] - predicted);
                let c =
                    [0, 1, 2].map(|j| (local[j] / steps[j]).round().clamp(-limit, limit) as i32);
                if c == [0, 0, 0] {
                    return None;
                }
                let moved = apply(predicted, frame, c, steps) - predicted;
                coeffs.push((moved.length() * weight, Coefficient { id: slot as u32, c }));
                Some(c)
            },
        );
    }
    coeffs.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.id.cmp(&b.1.id)));
    let order: Vec<Coefficient> = coeffs.into_iter().map(|(_, c)| c).collect();

    // Packets: the longest run (in importance order) whose sorted payload fits.
    let id_bits = bits_for(*offsets.last().unwrap());
    let room = payload_bits(opts.packet_bytes);
    let fits = |run: &[Coefficient]| {
        let mut s = run.to_vec();
        s.sort_unstable_by_key(|c| c.id);
        packet_cost(&s, id_bits).1 <= room
    };
    let mut runs: Vec<Vec<Coefficient>> = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let max_n = (order.len() - start).min(u16::MAX as usize).min(room);
        // fits(1) always holds: one coefficient needs at most 32 + 3·(2·(bits+4)+1) bits.
        let (mut lo_n, mut hi_n) = (1usize, max_n);
        while lo_n < hi_n {
            let mid = (lo_n + hi_n).div_ceil(2);
            if fits(&order[start..start + mid]) {
                lo_n = mid;
            } else {
                hi_n = mid - 1;
            }
        }
        let mut run = order[start..start + lo_n].to_vec();
        run.sort_unstable_by_key(|c| c.id);
        runs.push(run);
        start += lo_n;
    }
    header.coefficients = order.len() as u32;
    header.packets = runs.len() as u32;
    let mut bytes = header.to_bytes();
    let header_bytes = bytes.len();
    let stream_id = crc32fast::hash(&bytes[..header_bytes - 4]);
    let mut rank = 0u32;
    for run in &runs {
        bytes.extend_from_slice(&write_packet(
            rank,
            run,
            id_bits,
            opts.packet_bytes,
            stream_id,
        ));
        rank += run.len() as u32;
    }
    Ok(Encoded {
        bytes,
        header_bytes,
        packets: runs.len(),
        coefficients: order.len(),
        slots: *offsets.last().unwrap() as usize,
        per_packet: runs.iter().map(|r| r.len()).collect(),
        steps,
        reconstruction: r,
    })
}
