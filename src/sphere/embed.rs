//! Progressive embedding on the sphere: the tetrahedron at the end of the simplification is
//! placed on the sphere and the vertex splits are replayed in reverse, each new vertex placed
//! inside the kernel of its ring (so no face ever flips), then improved by flip-free moves
//! that lower the L2 stretch of its faces (Sander et al. 2001, as used by Praun & Hoppe 2003).
//!
//! Departure: the energy adds to the L2 stretch its inverse (the Dirichlet energy of
//! M -> sphere), weighted so that the sum is the symmetric Dirichlet energy of the map scaled
//! to M's area. L2 stretch alone tolerates shear, and the sampling of M that the sphere map
//! induces inherits it: at level 5, faces under 5° went 1914 → 133 on hammer.obj and
//! 1328 → 397 on armadillo.obj, with the area distortion no worse than before.

use super::simplify::Hierarchy;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

/// Orientation of a spherical triangle about the centre: the predicate of `count_flips`, with
/// a relative margin far above its rounding error, so that the test passes for every rotation
/// of the corners (`count_flips` sees the faces in their stored corner order), and no edge
/// shorter than [`MIN_EDGE`]. Without the last rule a corner that rounding had put on top of
/// another (2.5e-16 apart, where the direction between them is noise) passed by chance: on
/// an ellipsoid with axes 1, 0.1, 0.1 (`shapes::ellipsoid`, 5 subdivisions) the ring centroid
/// of an early split fell on a ring vertex, and a later split found no room beside it.
#[inline]
pub(crate) fn positive(a: DVec3, b: DVec3, c: DVec3) -> bool {
    let (ab, ac) = (b - a, c - a);
    let val = ab.cross(ac).dot(a + b + c);
    let (lb, lc) = (ab.length_squared(), ac.length_squared());
    val > 0.0
        && val * val > 1e-20 * lb * lc
        && lb.min(lc).min((c - b).length_squared()) > MIN_EDGE * MIN_EDGE
}

/// The shortest edge `positive` accepts between unit vectors (whose coordinates are exact to
/// about 1e-16).
pub(crate) const MIN_EDGE: f64 = 1e-12;

/// Tangent frame (e1, e2) at unit x with e1 x e2 = x.
#[inline]
fn frame(x: DVec3) -> (DVec3, DVec3) {
    let t = if x.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let e1 = x.cross(t).normalize();
    let e2 = x.cross(e1);
    (e1, e2)
}

/// The faces around one vertex: (b, c) with the face (v, b, c) counter-clockwise.
pub(crate) struct Fan<'a> {
    pub opp: &'a [[u32; 2]],
}

/// Level size from which the number of sweeps per level decreases (as 1/sqrt(size)).
const TAPER_FROM: f64 = 20000.0;

/// Parameters of the relaxation.
#[derive(Clone, Copy)]
pub(crate) struct Params {
    /// Global sweeps each time the vertex count has grown by `growth`.
    pub level_sweeps: usize,
    pub growth: f64,
    /// Sweeps at full resolution.
    pub final_sweeps: usize,
    /// Local stretch iterations for a newly inserted vertex.
    pub insert_iters: usize,
    /// Weight κ of the inverse stretch (the Dirichlet energy of M -> sphere) beside the L2
    /// stretch; κ = 1 makes the energy the symmetric Dirichlet energy of the map scaled to
    /// M's area, which penalises shear as well as compression.
    pub inverse_stretch: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            level_sweeps: 20,
            growth: 1.5,
            final_sweeps: 8,
            insert_iters: 4,
            inverse_stretch: 1.0,
        }
    }
}

#[inline]
fn fan_valid(x: DVec3, fan: &Fan, sp: &[DVec3]) -> bool {
    fan.opp
        .iter()
        .all(|&[b, c]| positive(x, sp[b as usize], sp[c as usize]))
}

/// L2 stretch (Sander et al. 2001) of one face, times its surface area `w`, with the
/// parameter triangle (q1, q2, q3) in the plane and the surface triangle (0, p2, p3); and its
/// gradient with respect to q1. None when the parameter triangle is not counter-clockwise.
#[inline]
fn face_stretch(
    q1: DVec2,
    q2: DVec2,
    q3: DVec2,
    p2: DVec3,
    p3: DVec3,
    w: f64,
    dw: f64,
) -> Option<(f64, DVec2)> {
    let (s1, t1) = (q1.x, q1.y);
    let (s2, t2, s3, t3) = (q2.x, q2.y, q3.x, q3.y);
    let dd = (s2 - s1) * (t3 - t1) - (s3 - s1) * (t2 - t1);
    if dd.is_nan() || dd <= 0.0 {
        return None;
    }
    let ns = p2 * (t3 - t1) + p3 * (t1 - t2);
    let nt = p2 * (s1 - s3) + p3 * (s2 - s1);
    let nn = ns.length_squared() + nt.length_squared();
    let inv = 1.0 / dd;
    // The inverse stretch nn / 4w² (the Dirichlet energy of M -> sphere), weighted by `dw`.
    let h = 0.5 * dw / w;
    let e = 0.5 * w * nn * inv * inv + h * nn;
    let dn_ds = 2.0 * nt.dot(p2 - p3);
    let dn_dt = 2.0 * ns.dot(p3 - p2);
    let k = 0.5 * w * inv * inv;
    let g = DVec2::new(
        k * (dn_ds - 2.0 * nn * (t2 - t3) * inv) + h * dn_ds,
        k * (dn_dt - 2.0 * nn * (s3 - s2) * inv) + h * dn_dt,
    );
    Some((e, g))
}

/// The fan of the free vertex: its outer sphere points, the 3D edge vectors on M from the free
/// vertex, and the surface areas of its faces.
pub(crate) struct Local {
    /// Weight of the inverse-stretch term (0: pure L2 stretch).
    pub dw: f64,
    y: Vec<[DVec3; 2]>,
    d: Vec<[DVec3; 2]>,
    w: Vec<f64>,
}

impl Local {
    pub(crate) fn new(dw: f64) -> Self {
        Self {
            dw,
            y: Vec::with_capacity(16),
            d: Vec::with_capacity(16),
            w: Vec::with_capacity(16),
        }
    }

    /// Stretch energy of the fan with the free vertex at the unit point x, each face's
    /// parameter triangle being its chord triangle projected onto the plane normal to the
    /// face's centroid direction (its signed area vanishes exactly when the spherical
    /// triangle degenerates, which makes the energy a barrier against flips). With `grad`,
    /// also an approximate gradient (frames held fixed) in the tangent plane at x.
    #[inline]
    fn eval(&self, x: DVec3, grad: bool) -> Option<(f64, DVec3)> {
        let mut e = 0.0;
        let mut g = DVec3::ZERO;
        for i in 0..self.w.len() {
            let [y, z] = self.y[i];
            let m = x + y + z;
            let ml = m.length();
            if ml.is_nan() || ml <= 1e-9 {
                return None;
            }
            let nrm = m / ml;
            let ey = y - x;
            let ez = z - x;
            let f1 = (ey - nrm * nrm.dot(ey)).try_normalize()?;
            let f2 = nrm.cross(f1);
            let q2 = DVec2::new(ey.dot(f1), ey.dot(f2));
            let q3 = DVec2::new(ez.dot(f1), ez.dot(f2));
            let [p2, p3] = self.d[i];
            let (ef, gf) = face_stretch(DVec2::ZERO, q2, q3, p2, p3, self.w[i], self.dw)?;
            e += ef;
            if grad {
                g += gf.x * f1 + gf.y * f2;
            }
        }
        if grad {
            g -= x * x.dot(g);
        }
        Some((e, g))
    }
}

/// Move `x` towards the (normalised) uniform centroid of its ring by backtracking; returns the
/// accepted position (x itself when nothing is accepted).
fn umbrella_move(x: DVec3, fan: &Fan, sp: &[DVec3]) -> DVec3 {
    let mut c = DVec3::ZERO;
    for &[b, _] in fan.opp {
        c += sp[b as usize];
    }
    let Some(target) = c.try_normalize() else {
        return x;
    };
    let mut t = 1.0;
    for _ in 0..12 {
        let cand = (x + t * (target - x)).normalize();
        if fan_valid(cand, fan, sp) {
            return cand;
        }
        t *= 0.5;
    }
    x
}

/// One flip-free stretch-descent step of vertex `v`. Returns the new position (the old one
/// when nothing improves).
fn relax_vertex(v: usize, fan: &Fan, sp: &[DVec3], mp: &[DVec3], local: &mut Local) -> DVec3 {
    let x = sp[v];
    local.y.clear();
    local.d.clear();
    local.w.clear();
    let p1 = mp[v];
    let mut rmin = f64::INFINITY;
    for &[b, c] in fan.opp {
        let (yb, yc) = (sp[b as usize], sp[c as usize]);
        rmin = rmin.min(yb.distance(x));
        let d2 = mp[b as usize] - p1;
        let d3 = mp[c as usize] - p1;
        local.y.push([yb, yc]);
        local.d.push([d2, d3]);
        local.w.push(0.5 * d2.cross(d3).length() + 1e-300);
    }
    let Some((e0, g)) = local.eval(x, true) else {
        return umbrella_move(x, fan, sp);
    };
    let gl = g.length();
    if gl <= 0.0 || !gl.is_finite() {
        return x;
    }
    let dir = -g / gl;
    let mut s = 0.5 * rmin;
    for _ in 0..16 {
        let cand = (x + s * dir).normalize();
        let ev = local.eval(cand, false);
        if let Some((e, _)) = ev
            && e < e0
            && fan_valid(cand, fan, sp)
        {
            return cand;
        }
        // parabola through (0, e0) with slope -gl and (s, e)
        let next = match ev {
            Some((e, _)) => {
                let den = 2.0 * (e - e0 + gl * s);
                if den > 0.0 { gl * s * s / den } else { 0.5 * s }
            }
            None => 0.5 * s,
        };
        s = next.clamp(0.1 * s, 0.5 * s);
    }
    x
}

/// CSR fans of the active vertices from the alive faces.
struct Fans {
    offsets: Vec<u32>,
    opp: Vec<[u32; 2]>,
}

impl Fans {
    fn build(n: usize, faces: &[[u32; 3]], alive: &[bool]) -> Self {
        let mut offsets = vec![0u32; n + 1];
        for (f, face) in faces.iter().enumerate() {
            if alive[f] {
                for &w in face {
                    offsets[w as usize + 1] += 1;
                }
            }
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut opp = vec![[0u32; 2]; offsets[n] as usize];
        for (f, &[a, b, c]) in faces.iter().enumerate() {
            if alive[f] {
                for (x, y, z) in [(a, b, c), (b, c, a), (c, a, b)] {
                    opp[fill[x as usize] as usize] = [y, z];
                    fill[x as usize] += 1;
                }
            }
        }
        Self { offsets, opp }
    }
    #[inline]
    fn fan(&self, v: usize) -> Fan<'_> {
        Fan {
            opp: &self.opp[self.offsets[v] as usize..self.offsets[v + 1] as usize],
        }
    }
}

/// Greedy colouring of the active vertices: classes of pairwise non-adjacent vertices.
fn colour_classes(active: &[u32], fans: &Fans, n: usize) -> Vec<Vec<u32>> {
    let mut colour = vec![u8::MAX; n];
    let mut classes: Vec<Vec<u32>> = Vec::new();
    for &v in active {
        let mut used = 0u64;
        for &[b, c] in fans.fan(v as usize).opp {
            for w in [b, c] {
                let cw = colour[w as usize];
                if cw < 64 {
                    used |= 1 << cw;
                }
            }
        }
        let k = (!used).trailing_zeros() as usize;
        let k = k.min(63);
        colour[v as usize] = k as u8;
        if classes.len() <= k {
            classes.resize(k + 1, Vec::new());
        }
        classes[k].push(v);
    }
    classes
}

/// Flip-free global sweeps over the active vertices (colour classes in parallel).
fn global_sweeps(
    sweeps: usize,
    active: &[u32],
    faces: &[[u32; 3]],
    alive: &[bool],
    sp: &mut [DVec3],
    mp: &[DVec3],
    dw: f64,
) {
    let n = sp.len();
    let fans = Fans::build(n, faces, alive);
    let classes = colour_classes(active, &fans, n);
    let mk = || Local::new(dw);
    let mut newpos: Vec<DVec3> = Vec::new();
    for _ in 0..sweeps {
        for class in &classes {
            if class.len() < 512 {
                let mut local = mk();
                for &v in class {
                    let p = relax_vertex(v as usize, &fans.fan(v as usize), sp, mp, &mut local);
                    sp[v as usize] = p;
                }
            } else {
                let spr: &[DVec3] = sp;
                class
                    .par_iter()
                    .map_init(mk, |local, &v| {
                        relax_vertex(v as usize, &fans.fan(v as usize), spr, mp, local)
                    })
                    .collect_into_vec(&mut newpos);
                for (&v, &p) in class.iter().zip(&newpos) {
                    sp[v as usize] = p;
                }
            }
        }
    }
}

/// Place v (split from u, with CCW fan `opp`) inside the kernel of its ring.
fn place_split(v: usize, u: usize, opp: &[[u32; 2]], sp: &[DVec3]) -> Result<DVec3, String> {
    let fan = Fan { opp };
    // the straightforward guess: the centroid of the ring
    let mut c = DVec3::ZERO;
    for &[b, _] in opp {
        c += sp[b as usize];
    }
    if let Some(t) = c.try_normalize()
        && fan_valid(t, &fan, sp)
    {
        return Ok(t);
    }
    // a point close to u inside the angular sector of u's old fan that v takes over
    let x = sp[u];
    let (e1, e2) = frame(x);
    let u32u = u as u32;
    let next = |a: u32| opp.iter().find(|&&[b, _]| b == a).map(|&[_, c]| c);
    let start = next(u32u).ok_or("split: u is not in the ring of v")?;
    let ang = |w: u32| {
        let y = sp[w as usize];
        y.dot(e2).atan2(y.dot(e1))
    };
    let mut path = vec![start];
    let mut cur = start;
    while let Some(nx) = next(cur) {
        if nx == u32u {
            break;
        }
        path.push(nx);
        cur = nx;
        if path.len() > opp.len() + 1 {
            return Err("split: the ring of v is not a cycle".into());
        }
    }
    let mut total = 0.0;
    let mut a0 = ang(path[0]);
    let base = a0;
    for &w in &path[1..] {
        let a1 = ang(w);
        let mut d = a1 - a0;
        while d <= 0.0 {
            d += std::f64::consts::TAU;
        }
        while d > std::f64::consts::TAU {
            d -= std::f64::consts::TAU;
        }
        total += d;
        a0 = a1;
    }
    let theta = base + 0.5 * total;
    let dir = theta.cos() * e1 + theta.sin() * e2;
    let mut eps = f64::INFINITY;
    for &[b, _] in opp {
        if b != u32u {
            eps = eps.min(sp[b as usize].distance(x));
        }
    }
    eps *= 0.25;
    let mut p0 = None;
    for _ in 0..80 {
        let cand = (x + eps * dir).normalize();
        if cand != x && fan_valid(cand, &fan, sp) {
            p0 = Some(cand);
            break;
        }
        eps *= 0.5;
    }
    let p0 = p0.ok_or_else(|| format!("split of vertex {v} from {u}: no valid position near u"))?;
    Ok(umbrella_move(p0, &fan, sp))
}

/// Replay the splits of `h` in reverse and return the sphere positions of all vertices.
pub(crate) fn embed(
    mp: &[DVec3],
    orig: &[[u32; 3]],
    h: &Hierarchy,
    params: Params,
) -> Result<Vec<DVec3>, String> {
    let n = mp.len();
    let nf = h.faces.len();
    // Weight of the inverse-stretch term: kappa * s^4 / 4 with s^2 = area(M) / 4 pi, so that
    // both terms are equal for a map that scales areas uniformly without shear.
    let area: f64 = orig
        .iter()
        .map(|&[a, b, c]| {
            let (a, b, c) = (mp[a as usize], mp[b as usize], mp[c as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let s2 = area / (4.0 * std::f64::consts::PI);
    let dw = params.inverse_stretch * s2 * s2 / 4.0;
    let mut faces = h.faces.clone();
    let mut alive = vec![false; nf];
    let mut sp = vec![DVec3::ZERO; n];
    // the tetrahedron
    let mut verts: Vec<u32> = Vec::new();
    for &f in &h.base_faces {
        alive[f as usize] = true;
        for &w in &faces[f as usize] {
            if !verts.contains(&w) {
                verts.push(w);
            }
        }
    }
    if verts.len() != 4 {
        return Err(format!(
            "base mesh has {} vertices instead of 4",
            verts.len()
        ));
    }
    let s = 1.0 / 3f64.sqrt();
    let tet = [
        DVec3::new(s, s, s),
        DVec3::new(s, -s, -s),
        DVec3::new(-s, s, -s),
        DVec3::new(-s, -s, s),
    ];
    for (i, &w) in verts.iter().enumerate() {
        sp[w as usize] = tet[i];
    }
    let ok = |sp: &[DVec3]| {
        h.base_faces.iter().all(|&f| {
            let [a, b, c] = faces[f as usize];
            positive(sp[a as usize], sp[b as usize], sp[c as usize])
        })
    };
    if !ok(&sp) {
        sp.swap(verts[0] as usize, verts[1] as usize);
        if !ok(&sp) {
            return Err("the base tetrahedron cannot be oriented".into());
        }
    }
    let mut active = verts.clone();
    let mut next_level = 16.0f64;
    let mut opp: Vec<[u32; 2]> = Vec::with_capacity(32);
    let mut local = Local::new(dw);
    for c in h.collapses.iter().rev() {
        let (v, u) = (c.v, c.u);
        opp.clear();
        for &f in &h.changed[c.start as usize..c.end as usize] {
            let fc = &mut faces[f as usize];
            for w in fc.iter_mut() {
                if *w == u {
                    *w = v;
                }
            }
        }
        for &f in h.changed[c.start as usize..c.end as usize]
            .iter()
            .chain(&c.removed)
        {
            alive[f as usize] = true;
            let [a, b, cc] = faces[f as usize];
            let o = if a == v {
                [b, cc]
            } else if b == v {
                [cc, a]
            } else {
                [a, b]
            };
            opp.push(o);
        }
        let p = place_split(v as usize, u as usize, &opp, &sp)?;
        sp[v as usize] = p;
        for _ in 0..params.insert_iters {
            let fan = Fan { opp: &opp };
            let p = relax_vertex(v as usize, &fan, &sp, mp, &mut local);
            if p == sp[v as usize] {
                break;
            }
            sp[v as usize] = p;
        }
        active.push(v);
        if active.len() as f64 >= next_level && active.len() < n {
            // the coarse levels set the layout of protrusions: relax them hard; taper the
            // sweeps at the large levels where one sweep costs most
            let taper = (TAPER_FROM / active.len() as f64).sqrt().min(1.0);
            let sweeps = ((params.level_sweeps as f64 * taper).round() as usize)
                .max(params.level_sweeps.min(6));
            global_sweeps(sweeps, &active, &faces, &alive, &mut sp, mp, dw);
            next_level = active.len() as f64 * params.growth;
        }
    }
    if active.len() != n {
        return Err(format!("replay reached {} of {} vertices", active.len(), n));
    }
    if faces != orig || alive.iter().any(|&a| !a) {
        return Err("replaying the vertex splits did not restore the input connectivity".into());
    }
    global_sweeps(
        params.final_sweeps,
        &active,
        &faces,
        &alive,
        &mut sp,
        mp,
        dw,
    );
    Ok(sp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretch_gradient_matches_finite_differences() {
        let (q2, q3) = (DVec2::new(1.0, 0.1), DVec2::new(-0.2, 0.9));
        let (p2, p3) = (DVec3::new(1.0, 0.2, 0.1), DVec3::new(0.1, 1.3, -0.2));
        let q = DVec2::new(0.05, -0.03);
        let f = |q1: DVec2| face_stretch(q1, q2, q3, p2, p3, 0.7, 0.3).unwrap();
        let g = f(q).1;
        let h = 1e-6;
        let gx = (f(q + DVec2::new(h, 0.0)).0 - f(q - DVec2::new(h, 0.0)).0) / (2.0 * h);
        let gy = (f(q + DVec2::new(0.0, h)).0 - f(q - DVec2::new(0.0, h)).0) / (2.0 * h);
        assert!(
            (g.x - gx).abs() < 1e-5 * (1.0 + gx.abs()),
            "{} vs {}",
            g.x,
            gx
        );
        assert!(
            (g.y - gy).abs() < 1e-5 * (1.0 + gy.abs()),
            "{} vs {}",
            g.y,
            gy
        );
    }
}
