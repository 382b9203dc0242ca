//! Progressive simplification of a closed genus-0 mesh by half-edge collapses down to a
//! tetrahedron. The collapse sequence is recorded so that the vertex splits can be replayed
//! exactly in reverse.

use glam::DVec3;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// One half-edge collapse v -> u.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Collapse {
    /// The removed vertex.
    pub v: u32,
    /// The vertex it was merged into (it does not move).
    pub u: u32,
    /// The two faces that contained the edge (u, v) and were deleted.
    pub removed: [u32; 2],
    /// Range into [`Hierarchy::changed`]: faces of v in which v was replaced by u.
    pub start: u32,
    pub end: u32,
}

/// The recorded collapse sequence and the final state (a tetrahedron).
pub(crate) struct Hierarchy {
    pub collapses: Vec<Collapse>,
    pub changed: Vec<u32>,
    /// Face contents at the end of the simplification. Dead faces keep the content they had
    /// when they were deleted, which is exactly their content when they are revived.
    pub faces: Vec<[u32; 3]>,
    /// The four faces alive at the end.
    pub base_faces: [u32; 4],
}

struct State<'a> {
    pos: &'a [DVec3],
    faces: Vec<[u32; 3]>,
    vf: Vec<Vec<u32>>,
    alive_v: Vec<bool>,
    stamp: Vec<u32>,
    stamp_id: u32,
    nbuf: Vec<u32>,
}

/// Maximum valence created by a collapse in the strict passes.
const MAX_VALENCE: usize = 16;

impl State<'_> {
    fn next_stamp(&mut self) -> u32 {
        if self.stamp_id >= u32::MAX - 4 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.stamp_id = 0;
        }
        self.stamp_id += 2;
        self.stamp_id
    }

    /// Distinct neighbours of a into self.nbuf.
    fn neighbours(&mut self, a: u32) {
        let s = self.next_stamp();
        self.nbuf.clear();
        for &f in &self.vf[a as usize] {
            for &w in &self.faces[f as usize] {
                if w != a && self.stamp[w as usize] != s {
                    self.stamp[w as usize] = s;
                    self.nbuf.push(w);
                }
            }
        }
    }

    /// Number of common neighbours of a and b, or None when (a, b) is not an edge.
    fn common_neighbours(&mut self, a: u32, b: u32) -> Option<usize> {
        let s = self.next_stamp();
        let mut is_edge = false;
        for &f in &self.vf[a as usize] {
            for &w in &self.faces[f as usize] {
                if w == b {
                    is_edge = true;
                }
                if w != a {
                    self.stamp[w as usize] = s;
                }
            }
        }
        if !is_edge {
            return None;
        }
        let mut count = 0;
        for &f in &self.vf[b as usize] {
            for &w in &self.faces[f as usize] {
                if w != b && w != a && self.stamp[w as usize] == s {
                    self.stamp[w as usize] = s + 1;
                    count += 1;
                }
            }
        }
        Some(count)
    }

    fn degree(&self, a: u32) -> usize {
        // closed manifold: one neighbour per incident face
        self.vf[a as usize].len()
    }

    /// Geometric quality of collapsing v -> u on M: the smallest cosine between the old and new
    /// normals of the faces that change. None when a face would become degenerate.
    fn collapse_quality(&self, v: u32, u: u32) -> Option<f64> {
        let mut worst = 1.0f64;
        let pu = self.pos[u as usize];
        for &f in &self.vf[v as usize] {
            let face = self.faces[f as usize];
            if face.contains(&u) {
                continue;
            }
            let [a, b, c] = face.map(|i| self.pos[i as usize]);
            let n0 = (b - a).cross(c - a);
            let [a2, b2, c2] = face.map(|i| if i == v { pu } else { self.pos[i as usize] });
            let n1 = (b2 - a2).cross(c2 - a2);
            let (l0, l1) = (n0.length(), n1.length());
            if l1 <= 1e-14 * l0.max(1e-300) || l1 == 0.0 {
                return None;
            }
            worst = worst.min(n0.dot(n1) / (l0 * l1));
        }
        Some(worst)
    }

    fn collapse(&mut self, v: u32, u: u32, h: &mut Hierarchy) {
        let mut removed = [u32::MAX; 2];
        let mut k = 0;
        let start = h.changed.len() as u32;
        let vfaces = std::mem::take(&mut self.vf[v as usize]);
        for &f in &vfaces {
            let face = self.faces[f as usize];
            if face.contains(&u) {
                removed[k] = f;
                k += 1;
                for &w in &face {
                    if w != v {
                        let list = &mut self.vf[w as usize];
                        if let Some(i) = list.iter().position(|&g| g == f) {
                            list.swap_remove(i);
                        }
                    }
                }
            } else {
                let fc = &mut self.faces[f as usize];
                for w in fc.iter_mut() {
                    if *w == v {
                        *w = u;
                    }
                }
                self.vf[u as usize].push(f);
                h.changed.push(f);
            }
        }
        debug_assert_eq!(k, 2);
        self.alive_v[v as usize] = false;
        h.collapses.push(Collapse {
            v,
            u,
            removed,
            start,
            end: h.changed.len() as u32,
        });
    }
}

fn key(len: f64) -> u64 {
    len.max(0.0).to_bits()
}

/// Simplify to a tetrahedron. `faces` must be a closed, oriented, genus-0 2-manifold.
pub(crate) fn simplify(pos: &[DVec3], faces: &[[u32; 3]]) -> Result<Hierarchy, String> {
    let n = pos.len();
    let mut vf: Vec<Vec<u32>> = vec![Vec::with_capacity(8); n];
    for (f, face) in faces.iter().enumerate() {
        for &w in face {
            vf[w as usize].push(f as u32);
        }
    }
    let mut st = State {
        pos,
        faces: faces.to_vec(),
        vf,
        alive_v: vec![true; n],
        stamp: vec![0; n],
        stamp_id: 0,
        nbuf: Vec::with_capacity(32),
    };
    let mut h = Hierarchy {
        collapses: Vec::with_capacity(n),
        changed: Vec::with_capacity(faces.len() * 3),
        faces: Vec::new(),
        base_faces: [0; 4],
    };
    let mut nv = n;
    let mut heap: BinaryHeap<Reverse<(u64, u32, u32)>> = BinaryHeap::with_capacity(faces.len() * 2);
    // strictness: 0 = valence cap and normal test, 1 = normal sign only, 2 = combinatorial only
    let mut strictness = 0u32;
    let mut buf = Vec::new();
    while nv > 4 {
        heap.clear();
        for a in 0..n as u32 {
            if !st.alive_v[a as usize] {
                continue;
            }
            st.neighbours(a);
            for &b in &st.nbuf {
                if a < b {
                    let l = pos[a as usize].distance(pos[b as usize]);
                    heap.push(Reverse((key(l), a, b)));
                }
            }
        }
        let before = nv;
        while let Some(Reverse((_, a, b))) = heap.pop() {
            if nv <= 4 {
                break;
            }
            if !st.alive_v[a as usize] || !st.alive_v[b as usize] {
                continue;
            }
            match st.common_neighbours(a, b) {
                Some(2) => {}
                _ => continue,
            }
            // choose the direction
            let mut best: Option<(f64, u32, u32)> = None;
            for (v, u) in [(a, b), (b, a)] {
                let q = if strictness >= 2 {
                    Some(0.0)
                } else {
                    if strictness == 0 && st.degree(u) + st.degree(v) - 4 > MAX_VALENCE {
                        continue;
                    }
                    st.collapse_quality(v, u)
                };
                let Some(q) = q else { continue };
                let min_q = if strictness == 0 { 0.2 } else { 0.0 };
                if strictness < 2 && q <= min_q {
                    continue;
                }
                if best.is_none_or(|(bq, _, _)| q > bq) {
                    best = Some((q, v, u));
                }
            }
            let Some((_, v, u)) = best else { continue };
            st.collapse(v, u, &mut h);
            nv -= 1;
            // new edges of u
            st.neighbours(u);
            buf.clear();
            buf.extend_from_slice(&st.nbuf);
            for &w in &buf {
                let l = pos[u as usize].distance(pos[w as usize]);
                heap.push(Reverse((key(l), u.min(w), u.max(w))));
            }
        }
        if nv == before {
            if strictness >= 2 {
                return Err(format!(
                    "simplification got stuck at {nv} vertices (no collapsible edge)"
                ));
            }
            strictness += 1;
        }
    }
    let mut base = Vec::new();
    for (f, face) in st.faces.iter().enumerate() {
        if face.iter().all(|&w| st.alive_v[w as usize])
            && st.vf[face[0] as usize].contains(&(f as u32))
        {
            base.push(f as u32);
        }
    }
    if base.len() != 4 {
        return Err(format!(
            "simplification ended with {} faces instead of 4",
            base.len()
        ));
    }
    h.base_faces = [base[0], base[1], base[2], base[3]];
    h.faces = st.faces;
    Ok(h)
}
