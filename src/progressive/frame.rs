//! The local frame in which detail coefficients are expressed (paper Sect. 8.1 leaves the frame
//! open; this is ours).
//!
//! A detail is quantized in an orthonormal frame (t1, t2, n) computed from the receiver's
//! current reconstruction of the coarser level, so that sender and receiver compute the same
//! frame bit for bit from the same positions. The normal component of a detail is usually the
//! largest (the prediction is smooth, the surface is not) and gets its own code parameter.
//! - A new (edge) vertex on the coarse edge a–b with opposite corners c (face a, b, c) and d
//!   (face b, a, d): n ∥ (b−a)×(c−a) + (a−b)×(d−b), t1 ∥ b−a made orthogonal to n.
//! - An old vertex v with ordered ring r0 … r(k−1) (Loop only): n ∥ Σ (r_j−v)×(r_{j+1}−v),
//!   t1 ∥ r0−v made orthogonal to n.
//!
//! Degenerate or non-finite input falls back to the coordinate axes, so a frame always exists
//! and is orthonormal.

use glam::DVec3;

/// An orthonormal frame: two tangents and the normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub t1: DVec3,
    pub t2: DVec3,
    pub n: DVec3,
}

impl Frame {
    pub const AXES: Frame = Frame {
        t1: DVec3::X,
        t2: DVec3::Y,
        n: DVec3::Z,
    };

    /// The frame with normal along `normal` and first tangent along `tangent` made orthogonal
    /// to it; falls back to axes where either is degenerate.
    pub fn new(normal: DVec3, tangent: DVec3) -> Frame {
        let len = normal.length();
        if !(len.is_finite() && len > 1e-300) {
            return Frame::AXES;
        }
        let n = normal / len;
        let mut t = tangent - tangent.dot(n) * n;
        let tl = t.length();
        if !(tl.is_finite() && tl > 1e-9 * tangent.length().max(1e-300)) {
            // The axis least aligned with n.
            let a = n.abs();
            let axis = if a.x <= a.y && a.x <= a.z {
                DVec3::X
            } else if a.y <= a.z {
                DVec3::Y
            } else {
                DVec3::Z
            };
            t = axis - axis.dot(n) * n;
        }
        let t1 = t.normalize();
        let t2 = n.cross(t1);
        Frame { t1, t2, n }
    }

    /// Frame of the new vertex on edge a–b (opposite corners c and d).
    pub fn of_edge(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> Frame {
        let n = (b - a).cross(c - a) + (a - b).cross(d - b);
        Frame::new(n, b - a)
    }

    /// Frame of an old vertex at `v` with its ordered (counter-clockwise) ring.
    pub fn of_vertex(v: DVec3, ring: impl Iterator<Item = DVec3> + Clone) -> Frame {
        let first = ring.clone().next().unwrap_or(v + DVec3::X);
        let mut n = DVec3::ZERO;
        let mut prev: Option<DVec3> = None;
        for r in ring.chain(std::iter::once(first)) {
            if let Some(p) = prev {
                n += (p - v).cross(r - v);
            }
            prev = Some(r);
        }
        Frame::new(n, first - v)
    }

    /// World vector to (t1, t2, n) components.
    #[inline]
    pub fn to_local(&self, d: DVec3) -> [f64; 3] {
        [d.dot(self.t1), d.dot(self.t2), d.dot(self.n)]
    }

    /// (t1, t2, n) components to a world vector.
    #[inline]
    pub fn to_world(&self, c: [f64; 3]) -> DVec3 {
        self.t1 * c[0] + self.t2 * c[1] + self.n * c[2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn orthonormal(f: &Frame) -> bool {
        let e = 1e-12;
        (f.t1.length() - 1.0).abs() < e
            && (f.t2.length() - 1.0).abs() < e
            && (f.n.length() - 1.0).abs() < e
            && f.t1.dot(f.t2).abs() < e
            && f.t1.dot(f.n).abs() < e
            && f.t2.dot(f.n).abs() < e
            && (f.t1.cross(f.t2) - f.n).length() < e
    }

    #[test]
    fn edge_frame_is_orthonormal_and_outward() {
        let (a, b) = (DVec3::ZERO, DVec3::X);
        let (c, d) = (DVec3::new(0.5, 1.0, 0.1), DVec3::new(0.5, -1.0, 0.1));
        let f = Frame::of_edge(a, b, c, d);
        assert!(orthonormal(&f));
        assert!(f.n.z > 0.99, "{:?}", f.n);
        assert!((f.t1 - DVec3::X).length() < 1e-12);
        let w = DVec3::new(0.3, -0.2, 0.7);
        let back = f.to_world(f.to_local(w));
        assert!((back - w).length() < 1e-15);
    }

    #[test]
    fn degenerate_input_falls_back_to_an_orthonormal_frame() {
        for (n, t) in [
            (DVec3::ZERO, DVec3::X),
            (DVec3::Z, DVec3::Z),
            (DVec3::splat(f64::NAN), DVec3::X),
            (DVec3::new(1.0, 1.0, 0.0), DVec3::ZERO),
        ] {
            assert!(orthonormal(&Frame::new(n, t)), "{n:?} {t:?}");
        }
    }
}
