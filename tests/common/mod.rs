//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The folder of real test meshes: `SHRINKWRAP_MESHES`, else `../shared/meshes`.
/// `None` (with a message) when it is absent, so that tests needing it can skip.
pub fn meshes_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("SHRINKWRAP_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes"));
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: mesh folder {} not found (set SHRINKWRAP_MESHES)",
            dir.display()
        );
        None
    }
}

/// The eight developer meshes of the shared set.
pub const REAL_MESHES: [&str; 8] = [
    "decimated-knight.off",
    "spot.obj",
    "fandisk.off",
    "hammer.obj",
    "armadillo.obj",
    "horse.ply",
    "scorpion.obj",
    "igea.ply",
];

/// Check the nesting convention between two consecutive levels, written independently of
/// the library: level k+1 keeps level k's vertices first, then one vertex per edge of level k
/// in order of first appearance (faces in order, edges a-b, b-c, c-a), and faces 4i..4i+3 are
/// [a,ab,ca], [ab,b,bc], [ca,bc,c], [ab,bc,ca].
pub fn check_nesting(
    coarse_v: usize,
    coarse: &[[u32; 3]],
    fine_v: usize,
    fine: &[[u32; 3]],
) -> Result<(), String> {
    use std::collections::HashMap;
    if fine.len() != 4 * coarse.len() {
        return Err(format!(
            "{} fine faces for {} coarse faces",
            fine.len(),
            coarse.len()
        ));
    }
    let mut edge_vertex: HashMap<(u32, u32), u32> = HashMap::new();
    let mut next = coarse_v as u32;
    for (i, &[a, b, c]) in coarse.iter().enumerate() {
        let mut id = |p: u32, q: u32| {
            *edge_vertex.entry((p.min(q), p.max(q))).or_insert_with(|| {
                next += 1;
                next - 1
            })
        };
        let (ab, bc, ca) = (id(a, b), id(b, c), id(c, a));
        let want = [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]];
        if fine[4 * i..4 * i + 4] != want {
            return Err(format!(
                "children of face {i} are {:?}, expected {:?}",
                &fine[4 * i..4 * i + 4],
                want
            ));
        }
    }
    if fine_v != next as usize {
        return Err(format!("fine level has {fine_v} vertices, expected {next}"));
    }
    Ok(())
}

/// V - E + F of a face list over `v` vertices.
pub fn euler(v: usize, faces: &[[u32; 3]]) -> i64 {
    let mut edges: Vec<(u32, u32)> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |k| (f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3]))))
        .collect();
    edges.sort_unstable();
    edges.dedup();
    v as i64 - edges.len() as i64 + faces.len() as i64
}

/// Every undirected edge in exactly two faces, once in each direction (closed, oriented).
pub fn closed_and_oriented(faces: &[[u32; 3]]) -> bool {
    let mut directed: Vec<(u32, u32)> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |k| (f[k], f[(k + 1) % 3])))
        .collect();
    directed.sort_unstable();
    if directed.windows(2).any(|w| w[0] == w[1]) {
        return false;
    }
    directed
        .iter()
        .all(|&(a, b)| directed.binary_search(&(b, a)).is_ok())
}

/// A small deterministic generator (xorshift64*), shared by the tests that need random inputs.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn next(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in the cube [-1, 1)^3.
    pub fn vec(&mut self) -> glam::DVec3 {
        glam::DVec3::new(self.next(), self.next(), self.next()) * 2.0 - 1.0
    }
    /// A random unit vector (uniform on the sphere).
    pub fn unit(&mut self) -> glam::DVec3 {
        loop {
            let p = self.vec();
            if p.length_squared() > 1e-4 && p.length_squared() <= 1.0 {
                return p.normalize();
            }
        }
    }
}

/// A point in the kernels' upload form (xyz, w = 0).
pub fn to4(p: glam::DVec3) -> shrinkwrap::kernels::Vec4 {
    [p.x as f32, p.y as f32, p.z as f32, 0.0]
}

/// The unit cube [0, 1]^3 as 12 outward triangles (vertex i at (i & 1, i >> 1 & 1, i >> 2 & 1),
/// each quad split along its first diagonal).
pub fn cube() -> shrinkwrap::TriMesh {
    let p = (0..8)
        .map(|i| glam::DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    // Quads, outward (counter-clockwise seen from outside).
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let f = quads
        .iter()
        .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
        .collect();
    shrinkwrap::TriMesh::new(p, f)
}

/// Vertices snapped onto corners and tips over all levels, from a `--report` JSON summary.
pub fn snapped_in(summary: &serde_json::Value) -> u64 {
    summary["per_level"]
        .as_array()
        .expect("per_level is a list")
        .iter()
        .map(|l| l["snapped"].as_u64().expect("snapped is a count"))
        .sum()
}
