//! The triangle mesh and its connectivity.
//!
//! Geometry (`positions`) and connectivity (`faces`) are flat caller-owned arrays; derived
//! connectivity (edges, vertex rings as CSR) is computed on demand by [`Topology`].

pub mod io;
pub mod validate;

use glam::DVec3;
use std::collections::HashMap;

/// A triangle mesh: vertex positions and counter-clockwise (outward) faces.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<DVec3>,
    pub faces: Vec<[u32; 3]>,
}

impl TriMesh {
    pub fn new(positions: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Self {
        Self { positions, faces }
    }

    /// The three corner positions of face `f`.
    #[inline]
    pub fn corners(&self, f: usize) -> [DVec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Area of face `f`.
    #[inline]
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.corners(f);
        0.5 * (b - a).cross(c - a).length()
    }

    /// Unnormalised normal (twice the area) of face `f`.
    #[inline]
    pub fn face_normal_scaled(&self, f: usize) -> DVec3 {
        let [a, b, c] = self.corners(f);
        (b - a).cross(c - a)
    }

    /// Total surface area.
    /// The area of every face, in face order.
    pub fn face_areas(&self) -> Vec<f64> {
        (0..self.faces.len()).map(|f| self.face_area(f)).collect()
    }

    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Signed volume (positive when the faces point outward). The tetrahedra are taken from
    /// the bounding-box centre, not the origin: far from the origin the terms are huge and
    /// cancel (a unit-size mesh at 3e5 from the origin gave the wrong sign).
    pub fn signed_volume(&self) -> f64 {
        let (lo, hi) = self.bounds();
        let o = 0.5 * (lo + hi);
        self.faces
            .iter()
            .map(|&[a, b, c]| {
                let (a, b, c) = (
                    self.positions[a as usize] - o,
                    self.positions[b as usize] - o,
                    self.positions[c as usize] - o,
                );
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Axis-aligned bounding box (min, max).
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for &p in &self.positions {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo, hi)
    }

    /// Length of the bounding-box diagonal.
    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bounds();
        (hi - lo).length()
    }

    /// Area-weighted vertex normals (unit length).
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut n = vec![DVec3::ZERO; self.positions.len()];
        for (f, &[a, b, c]) in self.faces.iter().enumerate() {
            let fnrm = self.face_normal_scaled(f);
            n[a as usize] += fnrm;
            n[b as usize] += fnrm;
            n[c as usize] += fnrm;
        }
        n.iter().map(|v| v.normalize_or_zero()).collect()
    }

    /// Euler characteristic V - E + F (counting every vertex).
    pub fn euler_characteristic(&self) -> i64 {
        let e = Topology::edges_of(&self.faces).len();
        self.positions.len() as i64 - e as i64 + self.faces.len() as i64
    }
}

/// Derived connectivity of a closed mesh: unique edges, and vertex rings in CSR form.
#[derive(Clone, Debug, Default)]
pub struct Topology {
    /// Unique undirected edges (lo, hi), in order of first appearance over the faces.
    pub edges: Vec<[u32; 2]>,
    /// For face f and corner k, the edge index of the edge (`faces[f][k]`, `faces[f][(k+1)%3]`).
    pub face_edges: Vec<[u32; 3]>,
    /// CSR offsets of the 1-ring of each vertex: neighbours of v are
    /// `ring[ring_offsets[v]..ring_offsets[v+1]]`.
    pub ring_offsets: Vec<u32>,
    pub ring: Vec<u32>,
}

impl Topology {
    /// Unique undirected edges of a face list, in order of first appearance.
    pub fn edges_of(faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
        Self::build_edges(faces).0
    }

    fn build_edges(faces: &[[u32; 3]]) -> (Vec<[u32; 2]>, Vec<[u32; 3]>) {
        let mut map: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 2);
        let mut edges = Vec::with_capacity(faces.len() * 3 / 2 + 1);
        let mut face_edges = Vec::with_capacity(faces.len());
        for f in faces {
            let mut fe = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                let id = *map.entry(key).or_insert_with(|| {
                    edges.push([key.0, key.1]);
                    (edges.len() - 1) as u32
                });
                fe[k] = id;
            }
            face_edges.push(fe);
        }
        (edges, face_edges)
    }

    pub fn new(vertex_count: usize, faces: &[[u32; 3]]) -> Self {
        let (edges, face_edges) = Self::build_edges(faces);
        let mut deg = vec![0u32; vertex_count + 1];
        for &[a, b] in &edges {
            deg[a as usize] += 1;
            deg[b as usize] += 1;
        }
        let mut ring_offsets = vec![0u32; vertex_count + 1];
        for v in 0..vertex_count {
            ring_offsets[v + 1] = ring_offsets[v] + deg[v];
        }
        let mut fill = ring_offsets.clone();
        let mut ring = vec![0u32; ring_offsets[vertex_count] as usize];
        for &[a, b] in &edges {
            ring[fill[a as usize] as usize] = b;
            fill[a as usize] += 1;
            ring[fill[b as usize] as usize] = a;
            fill[b as usize] += 1;
        }
        Self {
            edges,
            face_edges,
            ring_offsets,
            ring,
        }
    }

    /// For each ring slot, the opposite edge (a, b) of one face around the vertex, counter-
    /// clockwise (face (v, a, b)). On a closed manifold a vertex has as many faces as
    /// neighbours, so this shares `ring_offsets`; the slots of a vertex are in face order, not
    /// matched to `ring`.
    pub fn fan(&self, faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
        let n = self.ring_offsets.len() - 1;
        let mut fill: Vec<u32> = self.ring_offsets[..n].to_vec();
        let mut fan = vec![[0u32; 2]; self.ring.len()];
        for &[a, b, c] in faces {
            for (v, x, y) in [(a, b, c), (b, c, a), (c, a, b)] {
                let slot = fill[v as usize];
                if slot < self.ring_offsets[v as usize + 1] {
                    fan[slot as usize] = [x, y];
                    fill[v as usize] += 1;
                }
            }
        }
        fan
    }

    #[inline]
    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.ring[self.ring_offsets[v] as usize..self.ring_offsets[v + 1] as usize]
    }
}
