use shrinkwrap::*;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let m = mesh::io::read_mesh(std::path::Path::new(&a[1])).unwrap().mesh;
    let s = mesh::io::read_mesh(std::path::Path::new(&a[2])).unwrap().mesh;
    let cp = metrics::ClosestPoint::new(&s);
    let d = m.diagonal();
    let mut v: Vec<(f64, usize)> = m.positions.iter().enumerate().map(|(i, &p)| (cp.query(p).dist / d, i)).collect();
    v.sort_by(|x, y| y.0.total_cmp(&x.0));
    let (lo, hi) = m.bounds();
    println!("bounds {lo} {hi}");
    for &(dist, i) in v.iter().take(8) { println!("{:.4}% at {} {}", dist * 100.0, i, m.positions[i]); }
}
