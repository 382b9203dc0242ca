//! Input validation and safe repairs, run before any work (the paper's precondition, Sect. 2:
//! M is a closed, orientable 2-manifold of genus 0).
//!
//! Checks, in the order that gives each bad mesh the right reason: empty mesh; index range;
//! non-finite coordinates; degenerate faces; non-manifold edges; boundary edges (holes);
//! non-manifold (pinch) vertices; components; orientability; genus (chi = V - E + F = 2 - 2g).
//!
//! Repairs that cannot change the surface are applied with a note instead of failing:
//! unreferenced vertices are dropped; exactly duplicated positions on boundary edges are merged
//! when (and only when) that makes the mesh a closed manifold (meshes split at seams);
//! inconsistent face orientation is made consistent; an inward-facing mesh is turned outward.
//!
//! Vertex numbers in errors are those of the input mesh (before any renumbering).
//! Edge matching is sort-based over the 3F half-edges, so all of this is O(F log F).

use crate::{Error, Result, TriMesh};
use std::collections::HashMap;

/// Check that the mesh is a closed, manifold, single-component, genus-0, finite, non-degenerate
/// triangle mesh; apply the silently-safe repairs. Returns the repaired mesh and notes.
pub fn validate(mesh: TriMesh) -> Result<(TriMesh, Vec<String>)> {
    let mut notes = Vec::new();
    let TriMesh {
        positions,
        mut faces,
    } = mesh;
    if positions.is_empty() || faces.is_empty() {
        return Err(Error::EmptyMesh {
            vertices: positions.len(),
            faces: faces.len(),
        });
    }
    let nv0 = positions.len();
    for (face, f) in faces.iter().enumerate() {
        if let Some(&i) = f.iter().find(|&&i| i as usize >= nv0) {
            return Err(Error::IndexOutOfRange {
                face,
                index: i as u64,
                vertices: nv0,
            });
        }
    }

    // Drop unreferenced vertices; `orig[v]` is the input index of vertex v from here on.
    let (mut positions, mut orig) = compact(&positions, &mut faces);
    let dropped = nv0 - positions.len();
    if dropped > 0 {
        notes.push(format!("dropped {dropped} unreferenced vertices"));
    }

    for (v, p) in positions.iter().enumerate() {
        if let Some(value) = p.to_array().into_iter().find(|c| !c.is_finite()) {
            return Err(Error::NonFiniteCoordinate {
                vertex: orig[v] as usize,
                value,
            });
        }
    }

    let degenerate: Vec<usize> = (0..faces.len())
        .filter(|&f| {
            let [a, b, c] = faces[f];
            a == b || b == c || a == c || {
                let (pa, pb, pc) = (
                    positions[a as usize],
                    positions[b as usize],
                    positions[c as usize],
                );
                (pb - pa).cross(pc - pa) == glam::DVec3::ZERO
            }
        })
        .collect();
    if let Some(&first_face) = degenerate.first() {
        return Err(Error::DegenerateFaces {
            count: degenerate.len(),
            first_face,
        });
    }

    let mut edges = Edges::new(&faces);

    // A mesh split at seams: merge exactly equal positions on the boundary if that closes it.
    if !edges.boundary.is_empty()
        && edges.nonmanifold.is_empty()
        && let Some((p, o, f, e, merged)) = try_merge_boundary(&positions, &orig, &faces, &edges)
    {
        notes.push(format!(
            "merged {merged} duplicated vertices on {} boundary edges (the mesh was split at \
             seams); it is now closed",
            edges.boundary.len()
        ));
        (positions, orig, faces, edges) = (p, o, f, e);
    }

    if let Some(&[a, b]) = edges.nonmanifold.first() {
        return Err(Error::NonManifoldEdge {
            count: edges.nonmanifold.len(),
            first_edge: [orig[a as usize], orig[b as usize]],
        });
    }
    if let Some(&[a, b]) = edges.boundary.first() {
        return Err(Error::NotClosed {
            boundary_edges: edges.boundary.len(),
            boundary_loops: boundary_loops(positions.len(), &edges.boundary),
            first_edge: [orig[a as usize], orig[b as usize]],
        });
    }
    let pinched = fans(&faces, &edges);
    if let Some(&(v, n)) = pinched.first() {
        return Err(Error::NonManifoldVertex {
            count: pinched.len(),
            first_vertex: orig[v as usize] as usize,
            fans: n,
        });
    }

    // Edge-connected components.
    let mut uf = UnionFind::new(faces.len());
    for &(h1, h2) in &edges.pairs {
        uf.union(h1 / 3, h2 / 3);
    }
    let mut sizes: HashMap<u32, usize> = HashMap::new();
    for f in 0..faces.len() as u32 {
        *sizes.entry(uf.find(f)).or_default() += 1;
    }
    if sizes.len() > 1 {
        let mut sizes: Vec<usize> = sizes.into_values().collect();
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        return Err(Error::MultipleComponents {
            components: sizes.len(),
            sizes,
        });
    }

    let flipped = orient(&mut faces, &edges)?;
    if flipped > 0 {
        notes.push(format!(
            "made the face orientation consistent ({flipped} of {} faces flipped)",
            faces.len()
        ));
    }

    let euler = positions.len() as i64 - edges.unique as i64 + faces.len() as i64;
    if euler != 2 {
        return Err(Error::NotGenusZero {
            genus: (2 - euler) / 2,
            euler,
        });
    }

    let mut mesh = TriMesh::new(positions, faces);
    let vol = mesh.signed_volume();
    if vol < 0.0 {
        for f in &mut mesh.faces {
            f.swap(1, 2);
        }
        notes.push(format!(
            "the faces pointed inward (signed volume {vol:.3e}); flipped them outward"
        ));
    }
    Ok((mesh, notes))
}

/// Renumber the referenced vertices in order of index; returns the new positions and, for each
/// new vertex, its old index.
fn compact(positions: &[glam::DVec3], faces: &mut [[u32; 3]]) -> (Vec<glam::DVec3>, Vec<u32>) {
    let mut map = vec![u32::MAX; positions.len()];
    for f in faces.iter() {
        for &i in f {
            map[i as usize] = 0;
        }
    }
    let mut orig = Vec::with_capacity(positions.len());
    for (v, m) in map.iter_mut().enumerate() {
        if *m == 0 {
            *m = orig.len() as u32;
            orig.push(v as u32);
        }
    }
    for f in faces.iter_mut() {
        for i in f.iter_mut() {
            *i = map[*i as usize];
        }
    }
    (orig.iter().map(|&v| positions[v as usize]).collect(), orig)
}

/// Half-edge h = 3f + k runs from faces[f][k] to faces[f][(k+1)%3].
fn he_verts(faces: &[[u32; 3]], h: u32) -> (u32, u32) {
    let (f, k) = ((h / 3) as usize, (h % 3) as usize);
    (faces[f][k], faces[f][(k + 1) % 3])
}

/// Edge incidence by sorting half-edges on their undirected key.
struct Edges {
    /// Number of unique undirected edges.
    unique: usize,
    /// Edges with one face, as (from, to) of that face; sorted by key.
    boundary: Vec<[u32; 2]>,
    /// Edges with more than two faces (lo, hi).
    nonmanifold: Vec<[u32; 2]>,
    /// Half-edge pairs of the edges with exactly two faces.
    pairs: Vec<(u32, u32)>,
}

impl Edges {
    fn new(faces: &[[u32; 3]]) -> Self {
        let mut keys: Vec<(u64, u32)> = Vec::with_capacity(faces.len() * 3);
        for (f, face) in faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (face[k], face[(k + 1) % 3]);
                let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
                keys.push((key, (3 * f + k) as u32));
            }
        }
        keys.sort_unstable();
        let mut e = Edges {
            unique: 0,
            boundary: Vec::new(),
            nonmanifold: Vec::new(),
            pairs: Vec::with_capacity(keys.len() / 2),
        };
        let mut i = 0;
        while i < keys.len() {
            let mut j = i + 1;
            while j < keys.len() && keys[j].0 == keys[i].0 {
                j += 1;
            }
            e.unique += 1;
            let key = keys[i].0;
            match j - i {
                1 => {
                    let (a, b) = he_verts(faces, keys[i].1);
                    e.boundary.push([a, b]);
                }
                2 => e.pairs.push((keys[i].1, keys[i + 1].1)),
                _ => e.nonmanifold.push([(key >> 32) as u32, key as u32]),
            }
            i = j;
        }
        e
    }
}

/// Number of boundary loops: connected components of the boundary-edge graph.
fn boundary_loops(nv: usize, boundary: &[[u32; 2]]) -> usize {
    let mut uf = UnionFind::new(nv);
    for &[a, b] in boundary {
        uf.union(a, b);
    }
    let mut roots: Vec<u32> = boundary.iter().map(|&[a, _]| uf.find(a)).collect();
    roots.sort_unstable();
    roots.dedup();
    roots.len()
}

/// Vertices whose faces form more than one fan, with their fan counts, by vertex index.
fn fans(faces: &[[u32; 3]], edges: &Edges) -> Vec<(u32, usize)> {
    // Union the corners of a vertex across each manifold edge.
    let mut uf = UnionFind::new(faces.len() * 3);
    let corner_of = |f: usize, v: u32| -> u32 {
        let k = faces[f].iter().position(|&x| x == v).unwrap_or(0);
        (3 * f + k) as u32
    };
    for &(h1, h2) in &edges.pairs {
        let (a, b) = he_verts(faces, h1);
        let (f1, f2) = ((h1 / 3) as usize, (h2 / 3) as usize);
        uf.union(corner_of(f1, a), corner_of(f2, a));
        uf.union(corner_of(f1, b), corner_of(f2, b));
    }
    let mut vr: Vec<(u32, u32)> = (0..faces.len() * 3)
        .map(|c| (faces[c / 3][c % 3], uf.find(c as u32)))
        .collect();
    vr.sort_unstable();
    vr.dedup();
    let mut out = Vec::new();
    let mut i = 0;
    while i < vr.len() {
        let mut j = i + 1;
        while j < vr.len() && vr[j].0 == vr[i].0 {
            j += 1;
        }
        if j - i > 1 {
            out.push((vr[i].0, j - i));
        }
        i = j;
    }
    out
}

/// Make the orientation consistent by BFS over faces (one component); returns the number of
/// faces flipped, or NotOrientable.
fn orient(faces: &mut [[u32; 3]], edges: &Edges) -> Result<usize> {
    let nf = faces.len();
    // Face adjacency: for each face its (neighbour, same_direction) over its manifold edges.
    let mut adj: Vec<[(u32, bool); 3]> = vec![[(u32::MAX, false); 3]; nf];
    let mut fill = vec![0u8; nf];
    for &(h1, h2) in &edges.pairs {
        let same = he_verts(faces, h1) == he_verts(faces, h2);
        let (f1, f2) = (h1 / 3, h2 / 3);
        for (f, g) in [(f1, f2), (f2, f1)] {
            let k = fill[f as usize] as usize;
            if k < 3 {
                adj[f as usize][k] = (g, same);
                fill[f as usize] += 1;
            }
        }
    }
    // flip[f]: 0 unvisited, 1 keep, 2 flip.
    let mut flip = vec![0u8; nf];
    let mut queue = std::collections::VecDeque::new();
    for start in 0..nf {
        if flip[start] != 0 {
            continue;
        }
        flip[start] = 1;
        queue.push_back(start as u32);
        while let Some(f) = queue.pop_front() {
            for &(g, same) in &adj[f as usize] {
                if g == u32::MAX {
                    continue;
                }
                // Neighbours agree when they run the shared edge in opposite directions.
                let want = if same == (flip[f as usize] == 1) {
                    2
                } else {
                    1
                };
                match flip[g as usize] {
                    0 => {
                        flip[g as usize] = want;
                        queue.push_back(g);
                    }
                    s if s != want => return Err(Error::NotOrientable),
                    _ => {}
                }
            }
        }
    }
    // Flip the smaller class so the input's majority orientation is kept.
    let n_flip = flip.iter().filter(|&&s| s == 2).count();
    let target = if n_flip * 2 > nf { 1 } else { 2 };
    let mut count = 0;
    for (f, &s) in flip.iter().enumerate() {
        if s == target {
            faces[f].swap(1, 2);
            count += 1;
        }
    }
    Ok(count)
}

type Merged = (Vec<glam::DVec3>, Vec<u32>, Vec<[u32; 3]>, Edges, usize);

/// Merge boundary vertices with exactly equal positions; accept only a closed manifold result.
fn try_merge_boundary(
    positions: &[glam::DVec3],
    orig: &[u32],
    faces: &[[u32; 3]],
    edges: &Edges,
) -> Option<Merged> {
    let mut rep: Vec<u32> = (0..positions.len() as u32).collect();
    let mut seen: HashMap<[u64; 3], u32> = HashMap::with_capacity(edges.boundary.len() * 2);
    let mut merged = 0;
    let mut on_boundary: Vec<u32> = edges.boundary.iter().flatten().copied().collect();
    on_boundary.sort_unstable();
    on_boundary.dedup();
    for &v in &on_boundary {
        let p = positions[v as usize];
        let key = [
            (p.x + 0.0).to_bits(),
            (p.y + 0.0).to_bits(),
            (p.z + 0.0).to_bits(),
        ];
        match seen.get(&key) {
            Some(&r) => {
                rep[v as usize] = r;
                merged += 1;
            }
            None => {
                seen.insert(key, v);
            }
        }
    }
    if merged == 0 {
        return None;
    }
    let mut faces: Vec<[u32; 3]> = faces.iter().map(|f| f.map(|i| rep[i as usize])).collect();
    if faces.iter().any(|&[a, b, c]| a == b || b == c || a == c) {
        return None;
    }
    let (positions, sub) = compact(positions, &mut faces);
    let orig: Vec<u32> = sub.iter().map(|&v| orig[v as usize]).collect();
    let e = Edges::new(&faces);
    if !e.boundary.is_empty() || !e.nonmanifold.is_empty() {
        return None;
    }
    if !fans(&faces, &e).is_empty() {
        return None;
    }
    Some((positions, orig, faces, e, merged))
}

/// Union-find with path halving and union by size.
struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a as usize] < self.size[b as usize] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
    }
}
