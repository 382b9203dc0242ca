//! Bit-level packing of the stream: an MSB-first bit writer and reader, zig-zag signs and
//! Exp-Golomb codes of order k (paper Sect. 8.1 only says "send the coefficients"; the codes
//! are ours and are described in docs/STREAM.md).
//!
//! The reader never panics: every read past the end, and every code longer than the caller's
//! limit, is `None`.

/// Appends bits, most significant first, to a byte vector.
#[derive(Default)]
pub struct BitWriter {
    bytes: Vec<u8>,
    acc: u64,
    /// Bits held in `acc` (always < 8 between calls).
    held: u32,
}

impl BitWriter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Write the low `n` bits of `v` (n ≤ 56).
    pub fn put(&mut self, v: u64, n: u32) {
        debug_assert!(n <= 56);
        if n == 0 {
            return;
        }
        self.acc = (self.acc << n) | (v & ((1u64 << n) - 1));
        self.held += n;
        while self.held >= 8 {
            self.held -= 8;
            self.bytes.push((self.acc >> self.held) as u8);
        }
        self.acc &= (1u64 << self.held) - 1;
    }

    /// Exp-Golomb code of order `k` of `v`.
    pub fn put_eg(&mut self, v: u64, k: u32) {
        let x = v + (1u64 << k);
        let len = 64 - x.leading_zeros(); // bits of x, > k
        self.put(0, len - 1 - k);
        // x may have up to 57 bits for the values we write; split to respect `put`'s limit.
        if len > 32 {
            self.put(x >> 32, len - 32);
            self.put(x & 0xFFFF_FFFF, 32);
        } else {
            self.put(x, len);
        }
    }

    /// Bits written so far.
    pub fn len_bits(&self) -> usize {
        self.bytes.len() * 8 + self.held as usize
    }

    /// The bytes, the last one padded with zero bits.
    pub fn finish(mut self) -> Vec<u8> {
        if self.held > 0 {
            self.bytes.push((self.acc << (8 - self.held)) as u8);
        }
        self.bytes
    }
}

/// Reads bits, most significant first, from a byte slice.
pub struct BitReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> BitReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    fn bit(&mut self) -> Option<u64> {
        let byte = *self.bytes.get(self.pos >> 3)?;
        let b = (byte >> (7 - (self.pos & 7))) & 1;
        self.pos += 1;
        Some(b as u64)
    }

    /// Read `n` bits (n ≤ 64).
    pub fn get(&mut self, n: u32) -> Option<u64> {
        if self.pos + n as usize > self.bytes.len() * 8 {
            return None;
        }
        let mut v = 0u64;
        for _ in 0..n {
            v = (v << 1) | self.bit()?;
        }
        Some(v)
    }

    /// Exp-Golomb code of order `k`, refusing codes whose value needs more than `max_bits` bits.
    pub fn get_eg(&mut self, k: u32, max_bits: u32) -> Option<u64> {
        let mut zeros = 0u32;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros + k >= max_bits.min(63) {
                return None;
            }
        }
        let rest = self.get(zeros + k)?;
        let x = (1u64 << (zeros + k)) | rest;
        Some(x - (1u64 << k))
    }
}

/// Bits of the Exp-Golomb code of order `k` of `v`.
#[inline]
pub fn eg_len(v: u64, k: u32) -> u32 {
    let x = v + (1u64 << k);
    2 * (64 - x.leading_zeros()) - 1 - k
}

/// Signed to unsigned: 0, -1, 1, -2, 2 … → 0, 1, 2, 3, 4 …
#[inline]
pub fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

#[inline]
pub fn unzigzag(u: u64) -> i64 {
    ((u >> 1) as i64) ^ -((u & 1) as i64)
}

/// The order k in 0..=max_k that makes the Exp-Golomb codes of `values` shortest, and their
/// total length in bits.
pub fn best_order(values: impl Iterator<Item = u64> + Clone, max_k: u32) -> (u32, usize) {
    (0..=max_k)
        .map(|k| {
            (
                k,
                values.clone().map(|v| eg_len(v, k) as usize).sum::<usize>(),
            )
        })
        .min_by_key(|&(k, bits)| (bits, k))
        .unwrap_or((0, 0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_golomb_round_trips_and_lengths_agree() {
        let values = [0u64, 1, 2, 3, 7, 8, 100, 4095, 1 << 20, (1 << 40) + 3];
        for k in [0u32, 1, 3, 7, 12] {
            let mut w = BitWriter::new();
            w.put(0b101, 3);
            for &v in &values {
                w.put_eg(v, k);
            }
            let bits = w.len_bits();
            assert_eq!(
                bits,
                3 + values.iter().map(|&v| eg_len(v, k) as usize).sum::<usize>()
            );
            let bytes = w.finish();
            let mut r = BitReader::new(&bytes);
            assert_eq!(r.get(3), Some(0b101));
            for &v in &values {
                assert_eq!(r.get_eg(k, 60), Some(v), "k {k} v {v}");
            }
        }
    }

    #[test]
    fn zigzag_round_trips() {
        for v in [-5i64, -1, 0, 1, 2, i32::MAX as i64, i32::MIN as i64] {
            assert_eq!(unzigzag(zigzag(v)), v);
        }
        assert_eq!(zigzag(-1), 1);
        assert_eq!(zigzag(1), 2);
    }

    #[test]
    fn reader_refuses_overruns_and_long_codes() {
        let mut r = BitReader::new(&[0xFF]);
        assert_eq!(r.get(9), None);
        // All zeros: an Exp-Golomb prefix that never ends.
        let zeros = [0u8; 16];
        assert_eq!(BitReader::new(&zeros).get_eg(0, 40), None);
        assert_eq!(BitReader::new(&[]).get_eg(3, 40), None);
    }
}
