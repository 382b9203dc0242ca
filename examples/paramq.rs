use glam::DVec3;
use shrinkwrap::*;
fn main() {
    for a in std::env::args().skip(1) {
        let m = mesh::io::read_mesh(std::path::Path::new(&a)).unwrap().mesh;
        let (m, _) = mesh::validate::validate(m).unwrap();
        let s = sphere::parameterize(&m).unwrap();
        let mut r: Vec<f64> = m.faces.iter().map(|&[a, b, c]| {
            let (p0, p1, p2) = (m.positions[a as usize], m.positions[b as usize], m.positions[c as usize]);
            let (q0, q1, q2) = (s.points[a as usize], s.points[b as usize], s.points[c as usize]);
            // 2D frames
            let fr = |x0: DVec3, x1: DVec3, x2: DVec3| {
                let e1 = (x1 - x0).normalize();
                let n = (x1 - x0).cross(x2 - x0).normalize();
                let e2 = n.cross(e1);
                [((x1 - x0).dot(e1), 0.0), ((x2 - x0).dot(e1), (x2 - x0).dot(e2))]
            };
            let [(a1, _), (a2, b2)] = fr(p0, p1, p2);
            let [(c1, _), (c2, d2)] = fr(q0, q1, q2);
            // J maps P-edges to Q-edges: J*[a1 a2;0 b2] = [c1 c2;0 d2]
            let inv = |a1: f64, a2: f64, b2: f64| [[1.0 / a1, -a2 / (a1 * b2)], [0.0, 1.0 / b2]];
            let pi = inv(a1, a2, b2);
            let q = [[c1, c2], [0.0, d2]];
            let j = [[q[0][0] * pi[0][0] + q[0][1] * pi[1][0], q[0][0] * pi[0][1] + q[0][1] * pi[1][1]], [q[1][0] * pi[0][0] + q[1][1] * pi[1][0], q[1][0] * pi[0][1] + q[1][1] * pi[1][1]]];
            let (aa, bb, cc, dd) = (j[0][0], j[0][1], j[1][0], j[1][1]);
            let t = aa * aa + bb * bb + cc * cc + dd * dd;
            let det = (aa * dd - bb * cc).abs();
            let disc = (t * t - 4.0 * det * det).max(0.0).sqrt();
            let s1 = ((t + disc) / 2.0).sqrt();
            let s2 = ((t - disc) / 2.0).max(1e-300).sqrt();
            s1 / s2
        }).collect();
        r.sort_by(|a, b| a.total_cmp(b));
        let q = |f: f64| r[((r.len() - 1) as f64 * f) as usize];
        println!("{a}: anisotropy median {:.2} p90 {:.2} p99 {:.2} max {:.1}", q(0.5), q(0.9), q(0.99), q(1.0));
    }
}
