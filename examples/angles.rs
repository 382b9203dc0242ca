use shrinkwrap::*;
fn main() {
    for a in std::env::args().skip(1) {
        let m = mesh::io::read_mesh(std::path::Path::new(&a)).unwrap().mesh;
        let s = metrics::angle_stats(&m);
        println!("{a}: F {} min {:.1} p1 {:.1} mean {:.1} folds {}", m.faces.len(), s.min_deg, s.p1_deg, s.mean_deg, metrics::folded_edges(&m, -0.5));
    }
}
