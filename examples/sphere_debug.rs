use glam::DVec3;
use shrinkwrap::TriMesh;
use shrinkwrap::sphere::{parameterize, spherical_areas};
use std::collections::HashMap;
fn icosphere(levels: usize) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pos: Vec<DVec3> = [(-1.0, t, 0.0),(1.0, t, 0.0),(-1.0, -t, 0.0),(1.0, -t, 0.0),(0.0, -1.0, t),(0.0, 1.0, t),(0.0, -1.0, -t),(0.0, 1.0, -t),(t, 0.0, -1.0),(t, 0.0, 1.0),(-t, 0.0, -1.0),(-t, 0.0, 1.0)]
    .iter().map(|&(x, y, z)| DVec3::new(x, y, z).normalize()).collect();
    let mut faces: Vec<[u32; 3]> = vec![[0, 11, 5],[0, 5, 1],[0, 1, 7],[0, 7, 10],[0, 10, 11],[1, 5, 9],[5, 11, 4],[11, 10, 2],[10, 7, 6],[7, 1, 8],[3, 9, 4],[3, 4, 2],[3, 2, 6],[3, 6, 8],[3, 8, 9],[4, 9, 5],[2, 4, 11],[6, 2, 10],[8, 6, 7],[9, 8, 1]];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut nf = Vec::new();
        for &[a, b, c] in &faces {
            let mut m = |x: u32, y: u32| *mid.entry((x.min(y), x.max(y))).or_insert_with(|| { pos.push(((pos[x as usize] + pos[y as usize]) * 0.5).normalize()); (pos.len() - 1) as u32 });
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            nf.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = nf;
    }
    TriMesh::new(pos, faces)
}
fn main() {
    let m = icosphere(4);
    let map = parameterize(&m).unwrap();
    let a = spherical_areas(&map.points, &m.faces);
    let mut idx: Vec<usize> = (0..a.len()).collect();
    idx.sort_by(|&i, &j| a[j].total_cmp(&a[i]));
    for &f in &idx[..5] {
        let [x, y, z] = m.faces[f];
        println!("face {f} {:?} area {:.4} verts {:?}", m.faces[f], a[f], [map.points[x as usize], map.points[y as usize], map.points[z as usize]]);
        for v in [x, y, z] {
            let deg = m.faces.iter().filter(|fc| fc.contains(&v)).count();
            let hs: Vec<f64> = m.faces.iter().filter(|fc| fc.contains(&v)).flat_map(|fc| fc.iter().filter(|&&w| w != v).map(|&w| map.points[w as usize].dot(map.points[v as usize])).collect::<Vec<_>>()).collect();
            println!("  v {v} deg {deg} min h {:.3}", hs.iter().cloned().fold(1.0, f64::min));
        }
    }
}
