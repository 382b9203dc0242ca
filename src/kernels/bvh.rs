//! The bounding volume hierarchy both ray kernels traverse.
//!
//! Built by obvhs (PLOC + reinsertion) over slightly padded triangle boxes, so f32 rounding in
//! the slab test never culls a triangle a ray touches. The nodes are obvhs' 48-byte `Bvh2Node`,
//! reinterpreted as [`BvhNode`] (same bytes, a layout WGSL can declare). Traversal
//! ([`for_each_leaf_on_ray`]) is a fixed-size stack loop, written the way the shader does it.

use super::Vec4;
use bytemuck::{Pod, Zeroable};
use obvhs::{BvhBuildParams, aabb::Aabb, bvh2::builder::build_bvh2};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// One node of the BVH. Mirrors WGSL `struct BvhNode` (48 bytes) and obvhs' `Bvh2Node`.
/// `prim_count == 0`: inner node with children `first_index` and `first_index + 1`;
/// otherwise a leaf holding `prim_indices[first_index .. first_index + prim_count]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct BvhNode {
    pub min: [f32; 4],
    pub max: [f32; 4],
    pub prim_count: u32,
    pub first_index: u32,
    pub meta: [u32; 2],
}

const _: () = assert!(std::mem::size_of::<BvhNode>() == 48);
const _: () = assert!(std::mem::size_of::<obvhs::bvh2::node::Bvh2Node>() == 48);

/// Depth limit of the traversal stack (obvhs trees over a million triangles stay far below).
pub const STACK_SIZE: usize = 64;

/// A triangle mesh in upload form, with a BVH over its faces.
#[derive(Clone, Debug)]
pub struct MeshBvh {
    pub nodes: Vec<BvhNode>,
    /// Face index of each BVH primitive slot.
    pub prim_indices: Vec<u32>,
    /// Vertex positions (xyz, w = 0).
    pub vertices: Vec<Vec4>,
    /// Faces (three vertex indices, w = 0).
    pub faces: Vec<[u32; 4]>,
    /// Unique per build: the GPU backend uploads a BVH once and finds it again by this id, so
    /// a `MeshBvh` must not be changed after it is built (clones share the id and contents).
    id: u64,
}

impl MeshBvh {
    /// Build over the given vertices and faces. `pad` enlarges every triangle box, in absolute
    /// units, on top of a relative pad of 1e-6 of the box size.
    pub fn new(vertices: Vec<Vec4>, faces: &[[u32; 3]]) -> Self {
        let aabbs: Vec<Aabb> = faces
            .iter()
            .map(|f| {
                let mut lo = glam::Vec3A::splat(f32::INFINITY);
                let mut hi = glam::Vec3A::splat(f32::NEG_INFINITY);
                for &i in f {
                    let p = vertices[i as usize];
                    let p = glam::Vec3A::new(p[0], p[1], p[2]);
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
                let pad = (hi - lo)
                    .max_element()
                    .max(hi.abs().max(lo.abs()).max_element())
                    * 4e-6
                    + 1e-30;
                Aabb::new(lo - pad, hi + pad)
            })
            .collect();
        let bvh = build_bvh2(
            &aabbs,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        let nodes: Vec<BvhNode> = bytemuck::cast_slice(&bvh.nodes).to_vec();
        static NEXT_ID: AtomicU64 = AtomicU64::new(1);
        Self {
            nodes,
            prim_indices: bvh.primitive_indices,
            vertices,
            faces: faces.iter().map(|f| [f[0], f[1], f[2], 0]).collect(),
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// See the field `id`.
    pub fn id(&self) -> u64 {
        self.id
    }

    #[inline]
    pub fn triangle(&self, face: u32) -> [glam::Vec3; 3] {
        let f = self.faces[face as usize];
        [
            super::v3(self.vertices[f[0] as usize]),
            super::v3(self.vertices[f[1] as usize]),
            super::v3(self.vertices[f[2] as usize]),
        ]
    }
}

/// Component-wise reciprocal that stays finite (WGSL has no IEEE guarantees for 1/0).
#[inline]
pub fn safe_inverse(x: f32) -> f32 {
    if x.abs() < 1e-30 {
        if x.is_sign_negative() { -1e30 } else { 1e30 }
    } else {
        1.0 / x
    }
}

/// Does the segment `origin + t * dir`, t in [tmin, tmax], touch the node's box?
#[inline]
pub fn ray_hits_box(
    node: &BvhNode,
    origin: glam::Vec3,
    inv_dir: glam::Vec3,
    tmin: f32,
    tmax: f32,
) -> bool {
    let lo = (glam::Vec3::new(node.min[0], node.min[1], node.min[2]) - origin) * inv_dir;
    let hi = (glam::Vec3::new(node.max[0], node.max[1], node.max[2]) - origin) * inv_dir;
    let t0 = lo.min(hi).max_element().max(tmin);
    let t1 = lo.max(hi).min_element().min(tmax);
    t0 <= t1
}

/// Visit every face in a leaf whose box the segment touches, in the shader's stack order
/// (the second child is pushed first, so the first child is visited first).
///
/// `visit` returns its *reach* r: from then on the segment is cut to `[-r, r]` (within
/// `[tmin, tmax]`), so boxes the ray meets only farther than r from the origin are skipped.
/// A kernel that wants the nearest hit returns the |t| of its best hit so far (a face hit
/// farther away cannot win, and the padded boxes keep every face hit within r); one that
/// wants every face on the segment returns at least its bound (1e30: no cut); a negative
/// reach leaves the segment empty and ends the traversal. All finite, so that a GPU that does
/// not keep infinities cuts the same.
#[inline]
pub fn for_each_leaf_on_ray(
    bvh: &MeshBvh,
    origin: glam::Vec3,
    dir: glam::Vec3,
    mut tmin: f32,
    mut tmax: f32,
    mut visit: impl FnMut(u32) -> f32,
) {
    if bvh.nodes.is_empty() {
        return;
    }
    let inv_dir = glam::Vec3::new(
        safe_inverse(dir.x),
        safe_inverse(dir.y),
        safe_inverse(dir.z),
    );
    let mut stack = [0u32; STACK_SIZE];
    let mut sp = 1usize;
    stack[0] = 0;
    while sp > 0 {
        sp -= 1;
        let node = &bvh.nodes[stack[sp] as usize];
        if !ray_hits_box(node, origin, inv_dir, tmin, tmax) {
            continue;
        }
        if node.prim_count > 0 {
            for slot in node.first_index..node.first_index + node.prim_count {
                let reach = visit(bvh.prim_indices[slot as usize]);
                tmin = tmin.max(-reach);
                tmax = tmax.min(reach);
            }
        } else if sp + 2 <= STACK_SIZE {
            stack[sp] = node.first_index + 1;
            stack[sp + 1] = node.first_index;
            sp += 2;
        }
    }
}
