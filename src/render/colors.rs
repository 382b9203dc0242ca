//! Patch colours: a greedy colouring of the base mesh's faces in which faces that share an
//! edge always get different colours, and faces that share only a vertex do too where the
//! palette allows.

use crate::TriMesh;
use std::collections::HashMap;

/// Twelve distinct colours (sRGB), none white: Tableau 10 without its grey, plus two.
pub const PALETTE: [[u8; 3]; 12] = [
    [0x4e, 0x79, 0xa7],
    [0xf2, 0x8e, 0x2b],
    [0xe1, 0x57, 0x59],
    [0x76, 0xb7, 0xb2],
    [0x59, 0xa1, 0x4f],
    [0xed, 0xc9, 0x48],
    [0xb0, 0x7a, 0xa1],
    [0xff, 0x9d, 0xa7],
    [0x9c, 0x75, 0x5f],
    [0xa0, 0xcb, 0xe8],
    [0x8c, 0xd1, 0x7d],
    [0xff, 0xbe, 0x7d],
];

/// For each face of `base`, an index into [`PALETTE`]. Faces that share an edge get different
/// indices (always possible: a face has at most three edge neighbours in a manifold mesh,
/// and a non-manifold edge only adds constraints the twelve colours still meet unless more
/// than eleven faces meet there). Among the allowed colours the one used least so far wins,
/// preferring colours that no face sharing a vertex has.
pub fn patch_colors(base: &TriMesh) -> Vec<usize> {
    let n = base.faces.len();
    let mut edge_faces: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    let mut vertex_faces: Vec<Vec<usize>> = vec![Vec::new(); base.positions.len()];
    for (f, face) in base.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (face[k], face[(k + 1) % 3]);
            edge_faces.entry((a.min(b), a.max(b))).or_default().push(f);
            if let Some(list) = vertex_faces.get_mut(a as usize) {
                list.push(f);
            }
        }
    }
    let mut edge_nbrs: Vec<Vec<usize>> = vec![Vec::new(); n];
    for faces in edge_faces.values() {
        for &f in faces {
            edge_nbrs[f].extend(faces.iter().copied().filter(|&g| g != f));
        }
    }
    let mut color: Vec<Option<usize>> = vec![None; n];
    let mut used = [0usize; PALETTE.len()];
    for f in 0..n {
        let mut hard = [false; PALETTE.len()];
        let mut soft = [false; PALETTE.len()];
        for &g in &edge_nbrs[f] {
            if let Some(c) = color[g] {
                hard[c] = true;
            }
        }
        for &v in &base.faces[f] {
            for &g in vertex_faces
                .get(v as usize)
                .map_or(&[][..], |l| l.as_slice())
            {
                if let Some(c) = color[g] {
                    soft[c] = true;
                }
            }
        }
        let pick = |allowed: &dyn Fn(usize) -> bool| {
            (0..PALETTE.len())
                .filter(|&c| allowed(c))
                .min_by_key(|&c| used[c])
        };
        let c = pick(&|c| !hard[c] && !soft[c])
            .or_else(|| pick(&|c| !hard[c]))
            .unwrap_or(f % PALETTE.len());
        used[c] += 1;
        color[f] = Some(c);
    }
    color.into_iter().map(|c| c.unwrap_or(0)).collect()
}
