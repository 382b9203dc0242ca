//! Predictors of the next level (paper Sect. 8.1): the receiver subdivides its current
//! reconstruction of level k with a subdivision rule and takes the result as the prediction of
//! level k+1.
//!
//! - **Loop** (approximating; Loop 1987): an old vertex of valence n moves to
//!   (1 − nβ)·v + β·Σ ring, β = (5/8 − (3/8 + ¼·cos 2π/n)²)/n; the new vertex of edge a–b with
//!   opposite corners c, d is ⅜(a + b) + ⅛(c + d).
//! - **Modified Butterfly** (interpolating; Zorin, Schröder & Sweldens 1996): old vertices stay;
//!   the new vertex of edge a–b is
//!   - both ends of valence 6: the ten-point stencil with tension w = 0, i.e. the eight-point
//!     butterfly ½(a + b) + ⅛(c + d) − 1/16·(the four wing vertices);
//!   - one end of valence k ≠ 6 (the other 6): ¾·v + Σ_j s_j·r_j around that end v, with r_0
//!     the other end of the edge and the ring counted from it; k = 3: s = (5/12, −1/12, −1/12);
//!     k = 4: s = (3/8, 0, −1/8, 0); k ≥ 5: s_j = (¼ + cos(2πj/k) + ½·cos(4πj/k))/k;
//!   - both ends extraordinary: the mean of the two ends' stencils.
//!
//! Both work on any closed, oriented 2-manifold (any genus, any valence ≥ 3); there are no
//! boundary rules because the hierarchy has no boundary.
//!
//! The connectivity of the next level is [`subdivide::split`]'s, so the prediction of vertex
//! V_k + e is the new vertex of edge e of `split`'s edge list.

use crate::progressive::format::StreamError;
use crate::subdivide;
use glam::DVec3;
use std::f64::consts::PI;

/// Which subdivision rule predicts the next level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Predictor {
    Loop,
    Butterfly,
}

impl Predictor {
    /// Whether old vertices keep their position (then they carry no coefficient).
    pub fn interpolating(self) -> bool {
        matches!(self, Predictor::Butterfly)
    }
    pub fn name(self) -> &'static str {
        match self {
            Predictor::Loop => "loop",
            Predictor::Butterfly => "butterfly",
        }
    }
}

/// Loop's β for an old vertex of valence n.
pub fn loop_beta(n: usize) -> f64 {
    let n = n as f64;
    let c = 3.0 / 8.0 + 0.25 * (2.0 * PI / n).cos();
    (5.0 / 8.0 - c * c) / n
}

/// The modified Butterfly weights s_0 … s_(k−1) around an end of valence k ≠ 6 (the end itself
/// has weight ¾; s_0 belongs to the other end of the edge).
pub fn butterfly_weights(k: usize) -> Vec<f64> {
    match k {
        3 => vec![5.0 / 12.0, -1.0 / 12.0, -1.0 / 12.0],
        4 => vec![3.0 / 8.0, 0.0, -1.0 / 8.0, 0.0],
        _ => (0..k)
            .map(|j| {
                let t = 2.0 * PI * j as f64 / k as f64;
                (0.25 + t.cos() + 0.5 * (2.0 * t).cos()) / k as f64
            })
            .collect(),
    }
}

/// Connectivity of one level as the predictors need it: ordered rings and the edges that
/// become the next level's new vertices.
#[derive(Clone, Debug)]
pub struct Level {
    pub vertex_count: usize,
    pub faces: Vec<[u32; 3]>,
    /// Edge e becomes vertex `vertex_count + e` of the next level ([`subdivide::split`]'s order).
    pub edges: Vec<[u32; 2]>,
    /// CSR offsets of the counter-clockwise rings (seen from outside).
    pub ring_offsets: Vec<u32>,
    pub ring: Vec<u32>,
    /// For edge (a, b): where b sits in a's ring and where a sits in b's.
    pub edge_slots: Vec<[u32; 2]>,
    /// Faces of the next level (the 1-to-4 split of `faces`).
    pub next_faces: Vec<[u32; 3]>,
}

impl Level {
    /// Build and check the connectivity of a closed, oriented 2-manifold face list over
    /// `vertex_count` vertices (every vertex used, one fan per vertex, each directed edge once
    /// and its reverse once).
    pub fn new(vertex_count: usize, faces: Vec<[u32; 3]>) -> Result<Level, StreamError> {
        let bad = |m: String| StreamError::BadConnectivity(m);
        if vertex_count < 4 || faces.len() < 4 {
            return Err(bad(format!(
                "{vertex_count} vertices and {} faces cannot close a surface",
                faces.len()
            )));
        }
        // Each vertex's fan: (x, y) for each face (v, x, y).
        let mut degree = vec![0u32; vertex_count + 1];
        for (f, face) in faces.iter().enumerate() {
            for &v in face {
                if v as usize >= vertex_count {
                    return Err(bad(format!("face {f} refers to vertex {v}")));
                }
                degree[v as usize] += 1;
            }
            if face[0] == face[1] || face[1] == face[2] || face[2] == face[0] {
                return Err(bad(format!("face {f} repeats a vertex")));
            }
        }
        let mut offsets = vec![0u32; vertex_count + 1];
        for v in 0..vertex_count {
            if degree[v] < 3 {
                return Err(bad(format!(
                    "vertex {v} is in {} faces (need ≥ 3)",
                    degree[v]
                )));
            }
            offsets[v + 1] = offsets[v] + degree[v];
        }
        let mut fill = offsets.clone();
        let mut fan = vec![[0u32; 2]; offsets[vertex_count] as usize];
        for &[a, b, c] in &faces {
            for (v, x, y) in [(a, b, c), (b, c, a), (c, a, b)] {
                fan[fill[v as usize] as usize] = [x, y];
                fill[v as usize] += 1;
            }
        }
        // Chain each fan into one counter-clockwise cycle: after x comes y.
        let mut ring = vec![0u32; fan.len()];
        for v in 0..vertex_count {
            let (lo, hi) = (offsets[v] as usize, offsets[v + 1] as usize);
            let pairs = &fan[lo..hi];
            let mut cur = pairs[0][0];
            for slot in &mut ring[lo..hi] {
                *slot = cur;
                let mut next = pairs.iter().filter(|p| p[0] == cur).map(|p| p[1]);
                match (next.next(), next.next()) {
                    (Some(n), None) => cur = n,
                    _ => {
                        return Err(bad(format!(
                            "vertex {v} is not a single closed fan (non-manifold, open or inconsistently oriented)"
                        )));
                    }
                }
            }
            if cur != pairs[0][0] || {
                let mut s = ring[lo..hi].to_vec();
                s.sort_unstable();
                s.windows(2).any(|w| w[0] == w[1])
            } {
                return Err(bad(format!(
                    "vertex {v} is not a single closed fan (non-manifold, open or inconsistently oriented)"
                )));
            }
        }
        let split = subdivide::split(vertex_count, &faces);
        let find = |v: u32, w: u32| -> Option<u32> {
            let (lo, hi) = (offsets[v as usize], offsets[v as usize + 1]);
            (lo..hi).find(|&s| ring[s as usize] == w).map(|s| s - lo)
        };
        let mut edge_slots = Vec::with_capacity(split.edges.len());
        for &[a, b] in &split.edges {
            match (find(a, b), find(b, a)) {
                (Some(i), Some(j)) => edge_slots.push([i, j]),
                _ => return Err(bad(format!("edge {a}-{b} is not shared by two faces"))),
            }
        }
        // A closed 2-manifold: E = 3F/2.
        if 2 * split.edges.len() != 3 * faces.len() {
            return Err(bad("some edge is not shared by exactly two faces".into()));
        }
        Ok(Level {
            vertex_count,
            faces,
            edges: split.edges,
            ring_offsets: offsets,
            ring,
            edge_slots,
            next_faces: split.faces,
        })
    }

    /// The level after the 1-to-4 split (connectivity only).
    pub fn refine(&self) -> Result<Level, StreamError> {
        Level::new(self.next_vertex_count(), self.next_faces.clone())
    }

    /// The ordered ring of `v`.
    #[inline]
    pub fn ring(&self, v: usize) -> &[u32] {
        &self.ring[self.ring_offsets[v] as usize..self.ring_offsets[v + 1] as usize]
    }

    /// Vertex count of the next level.
    pub fn next_vertex_count(&self) -> usize {
        self.vertex_count + self.edges.len()
    }

    /// The opposite corners (c, d) of edge e = (a, b): faces (a, b, c) and (b, a, d).
    #[inline]
    pub fn opposite(&self, e: usize) -> (u32, u32) {
        let [a, _] = self.edges[e];
        let ra = self.ring(a as usize);
        let i = self.edge_slots[e][0] as usize;
        let k = ra.len();
        (ra[(i + 1) % k], ra[(i + k - 1) % k])
    }
}

/// Predict the next level's positions from `p` (positions of `level`).
pub fn predict(predictor: Predictor, level: &Level, p: &[DVec3]) -> Vec<DVec3> {
    let v0 = level.vertex_count;
    let mut out = Vec::with_capacity(level.next_vertex_count());
    match predictor {
        Predictor::Loop => {
            for v in 0..v0 {
                let ring = level.ring(v);
                let beta = loop_beta(ring.len());
                let sum: DVec3 = ring.iter().map(|&r| p[r as usize]).sum();
                out.push((1.0 - ring.len() as f64 * beta) * p[v] + beta * sum);
            }
            for (e, &[a, b]) in level.edges.iter().enumerate() {
                let (c, d) = level.opposite(e);
                out.push(
                    0.375 * (p[a as usize] + p[b as usize])
                        + 0.125 * (p[c as usize] + p[d as usize]),
                );
            }
        }
        Predictor::Butterfly => {
            out.extend_from_slice(&p[..v0]);
            for (e, &[a, b]) in level.edges.iter().enumerate() {
                out.push(butterfly_edge(level, p, e, a as usize, b as usize));
            }
        }
    }
    out
}

/// Around end `v` of an edge, with the other end at ring slot `i`: the extraordinary stencil.
fn butterfly_end(level: &Level, p: &[DVec3], v: usize, i: usize) -> DVec3 {
    let ring = level.ring(v);
    let k = ring.len();
    let s = butterfly_weights(k);
    let mut q = 0.75 * p[v];
    for (j, w) in s.iter().enumerate() {
        q += *w * p[ring[(i + j) % k] as usize];
    }
    q
}

fn butterfly_edge(level: &Level, p: &[DVec3], e: usize, a: usize, b: usize) -> DVec3 {
    let [ia, ib] = level.edge_slots[e];
    let (ra, rb) = (level.ring(a), level.ring(b));
    let (na, nb) = (ra.len(), rb.len());
    match (na == 6, nb == 6) {
        (true, true) => {
            let (i, j) = (ia as usize, ib as usize);
            let at = |r: &[u32], s: usize| p[r[s % 6] as usize];
            0.5 * (p[a] + p[b]) + 0.125 * (at(ra, i + 1) + at(ra, i + 5))
                - 0.0625 * (at(ra, i + 2) + at(ra, i + 4) + at(rb, j + 2) + at(rb, j + 4))
        }
        (false, true) => butterfly_end(level, p, a, ia as usize),
        (true, false) => butterfly_end(level, p, b, ib as usize),
        (false, false) => {
            0.5 * (butterfly_end(level, p, a, ia as usize)
                + butterfly_end(level, p, b, ib as usize))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_beta_known_values() {
        assert!((loop_beta(3) - 3.0 / 16.0).abs() < 1e-15);
        assert!((loop_beta(6) - 1.0 / 16.0).abs() < 1e-15);
    }

    #[test]
    fn butterfly_weights_have_linear_precision() {
        // With the end's weight ¾, the weights sum to 1, and for a ring on the unit circle at
        // angles 2πj/k the new vertex lands on the midpoint (½, 0) of the edge to r_0.
        for k in [3usize, 4, 5, 7, 8, 9, 12] {
            let s = butterfly_weights(k);
            let sum: f64 = s.iter().sum();
            assert!((sum - 0.25).abs() < 1e-14, "k {k} sum {sum}");
            let (mut x, mut y) = (0.0, 0.0);
            for (j, w) in s.iter().enumerate() {
                let t = 2.0 * PI * j as f64 / k as f64;
                x += w * t.cos();
                y += w * t.sin();
            }
            assert!(
                (x - 0.5).abs() < 1e-14 && y.abs() < 1e-14,
                "k {k}: ({x}, {y})"
            );
        }
    }
}
