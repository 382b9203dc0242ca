use glam::DVec3;
use shrinkwrap::*;
fn main() {
    let (mut p, mut f) = base::icosahedron();
    for _ in 0..5 {
        let s = subdivide::split(p.len(), &f);
        for e in &s.edges { p.push((p[e[0] as usize] + p[e[1] as usize]).normalize()); }
        f = s.faces;
    }
    let sphere = p.clone();
    let pos: Vec<DVec3> = p.iter().map(|q| DVec3::new(q.x * 3.0, q.y, q.z * 0.5 + q.x*q.x)).collect();
    let m = TriMesh::new(pos, f);
    let t = std::time::Instant::now();
    let b = base::build(&m, &sphere, &base::BaseOptions::default());
    println!("base {} faces cv {:.3} splits {} steps {} in {:?}", b.faces.len(), b.cell_area_cv, b.splits, b.relax_steps, t.elapsed());
    let s = wrap::Surfaces::new(&m, &sphere);
    let h = wrap::wrap(&kernels::CpuKernels, &s, &b, &wrap::WrapOptions::default(), &|_, _, _| {}).unwrap();
    for st in &h.stats { println!("{:?}", st); }
    println!("total {:?}", t.elapsed());
}
