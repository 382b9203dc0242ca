//! The 1-to-4 split that links the levels of the hierarchy (paper Sect. 2).
//!
//! Conventions (relied on by the output files and their readers): level k+1 keeps level k's
//! vertices as its first V_k vertices, followed by one new vertex per edge of level k, in the
//! order edges first appear when walking faces in order and, inside a face (a, b, c), its edges
//! a–b, b–c, c–a. Faces 4i..4i+3 of level k+1 are the children of face i of level k:
//! [a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca].
//!
//! Alongside, each vertex carries its place in the base mesh S0: a base face and barycentric
//! coordinates in it (dyadic, so exact in f64) — the parameterization of S_m over S0.

use crate::mesh::Topology;
use serde::Serialize;

/// One subdivision step of the connectivity.
#[derive(Clone, Debug)]
pub struct Split {
    /// Faces of the finer level.
    pub faces: Vec<[u32; 3]>,
    /// Edges of the coarser level; edge e becomes vertex `coarse_vertex_count + e`.
    pub edges: Vec<[u32; 2]>,
}

/// Split every face of a closed mesh with `vertex_count` vertices into four.
pub fn split(vertex_count: usize, faces: &[[u32; 3]]) -> Split {
    let topo = Topology::new(vertex_count, faces);
    let base = vertex_count as u32;
    let mut fine = Vec::with_capacity(faces.len() * 4);
    for (f, &[a, b, c]) in faces.iter().enumerate() {
        let [e0, e1, e2] = topo.face_edges[f];
        let (ab, bc, ca) = (base + e0, base + e1, base + e2);
        fine.push([a, ab, ca]);
        fine.push([ab, b, bc]);
        fine.push([ca, bc, c]);
        fine.push([ab, bc, ca]);
    }
    Split {
        faces: fine,
        edges: topo.edges,
    }
}

/// Where a vertex of the hierarchy sits in the base mesh.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BaseCoord {
    pub face: u32,
    pub bary: [f64; 3],
}

/// Base coordinates of every vertex, and of every face's corners, at one level.
#[derive(Clone, Debug)]
pub struct BaseParam {
    pub vertices: Vec<BaseCoord>,
    /// For each face, the barycentric coordinates of its three corners in its base face
    /// (face i of level k descends from base face i >> 2k).
    corners: Vec<[[f64; 3]; 3]>,
    level: u32,
}

impl BaseParam {
    /// Level 0: every base vertex in the first base face that holds it.
    pub fn base(vertex_count: usize, faces: &[[u32; 3]]) -> Self {
        let mut vertices = vec![None; vertex_count];
        for (f, face) in faces.iter().enumerate() {
            for (k, &v) in face.iter().enumerate() {
                if vertices[v as usize].is_none() {
                    let mut bary = [0.0; 3];
                    bary[k] = 1.0;
                    vertices[v as usize] = Some(BaseCoord {
                        face: f as u32,
                        bary,
                    });
                }
            }
        }
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        Self {
            vertices: vertices
                .into_iter()
                .map(|c| {
                    c.unwrap_or(BaseCoord {
                        face: 0,
                        bary: [1.0, 0.0, 0.0],
                    })
                })
                .collect(),
            corners: vec![id; faces.len()],
            level: 0,
        }
    }

    /// Follow one split: new edge vertices get the midpoint of their edge's corners, in the
    /// base face of the first face that holds the edge.
    pub fn refine(&self, coarse_faces: &[[u32; 3]], split: &Split) -> Self {
        let v0 = self.vertices.len();
        let mut vertices = self.vertices.clone();
        vertices.resize(
            v0 + split.edges.len(),
            BaseCoord {
                face: 0,
                bary: [0.0; 3],
            },
        );
        let mut done = vec![false; split.edges.len()];
        let mut corners = Vec::with_capacity(coarse_faces.len() * 4);
        let mid = |p: [f64; 3], q: [f64; 3]| {
            [
                0.5 * (p[0] + q[0]),
                0.5 * (p[1] + q[1]),
                0.5 * (p[2] + q[2]),
            ]
        };
        for (f, _) in coarse_faces.iter().enumerate() {
            let [a, b, c] = self.corners[f];
            let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
            let base_face = (f >> (2 * self.level)) as u32;
            // Edge vertex ids from the first child's corners: [a, ab, ca], [ab, b, bc].
            let kids = &split.faces[4 * f..4 * f + 4];
            for (vid, bary) in [(kids[0][1], ab), (kids[1][2], bc), (kids[0][2], ca)] {
                let e = vid as usize - v0;
                if !done[e] {
                    done[e] = true;
                    vertices[vid as usize] = BaseCoord {
                        face: base_face,
                        bary,
                    };
                }
            }
            corners.push([a, ab, ca]);
            corners.push([ab, b, bc]);
            corners.push([ca, bc, c]);
            corners.push([ab, bc, ca]);
        }
        Self {
            vertices,
            corners,
            level: self.level + 1,
        }
    }
}
