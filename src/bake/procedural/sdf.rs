//! The SDF toolkit: primitives, CSG, smooth blends, shells, transforms and superquadrics.

use std::f32::consts::PI;

use glam::{Quat, Vec2, Vec3};

use super::noise::Noise;

/// A signed distance field (negative inside), or a conservative
/// approximation of one. Primitives are centred at the origin; the axis of
/// symmetry of capsule, cylinder, cone and torus is +Y.
#[derive(Clone, Debug, PartialEq)]
pub enum Sdf {
    Sphere {
        radius: f32,
    },
    /// Axis-aligned box with half extents `half`.
    Box {
        half: Vec3,
    },
    /// Box with outer half extents `half` and edges rounded by `radius`.
    RoundBox {
        half: Vec3,
        radius: f32,
    },
    /// Segment from (0,-h,0) to (0,h,0) swept by a ball.
    Capsule {
        half_length: f32,
        radius: f32,
    },
    /// Capped cylinder, edges rounded by `rounding`.
    Cylinder {
        half_height: f32,
        radius: f32,
        rounding: f32,
    },
    /// Two spheres (bottom at y = -height/2, top at +height/2) and the cone
    /// tangent to both (exact SDF; needs |bottom - top| < height).
    RoundCone {
        bottom_radius: f32,
        top_radius: f32,
        height: f32,
    },
    /// Torus in the XZ plane; the tube cross-section is the L^p ball of
    /// radius `minor` with p = `cross_power` >= 2 (2: round, large: square).
    Torus {
        major: f32,
        minor: f32,
        cross_power: f32,
    },
    Superquadric(Superquadric),
    /// `normal . p - offset` (negative below the plane).
    HalfSpace {
        normal: Vec3,
        offset: f32,
    },
    /// An SDF scaled, rotated and translated (see [`Transformed`]).
    Transform(Box<Transformed>),
    Union(Vec<Sdf>),
    /// Polynomial smooth minimum with blend radius `k`.
    SmoothUnion {
        children: Vec<Sdf>,
        k: f32,
    },
    Intersection(Vec<Sdf>),
    /// `base` minus every cutter (smooth maximum with radius `k` if `k > 0`).
    Difference {
        base: Box<Sdf>,
        cutters: Vec<Sdf>,
        k: f32,
    },
    /// Onion: the wall `|d| < half_thickness` around the surface of `inner`.
    Shell {
        inner: Box<Sdf>,
        half_thickness: f32,
    },
    /// `d + amplitude * noise(p)`.
    Displace {
        inner: Box<Sdf>,
        noise: Noise,
        amplitude: f32,
    },
}

impl Sdf {
    /// A superellipsoid (see [`Superquadric::new`]).
    pub fn superquadric(radii: Vec3, e1: f32, e2: f32) -> Sdf {
        Sdf::Superquadric(Superquadric::new(radii, e1, e2))
    }

    /// A round torus.
    pub fn torus(major: f32, minor: f32) -> Sdf {
        Sdf::Torus {
            major,
            minor,
            cross_power: 2.0,
        }
    }

    /// `self` scaled, rotated and translated (see [`Sdf::Transform`]).
    pub fn transformed(self, rotation: Quat, translation: Vec3, scale: Vec3) -> Sdf {
        Sdf::Transform(Box::new(Transformed {
            inner: self,
            rotation,
            translation,
            scale: scale.max(Vec3::splat(1e-6)),
        }))
    }

    pub fn translated(self, translation: Vec3) -> Sdf {
        self.transformed(Quat::IDENTITY, translation, Vec3::ONE)
    }

    pub fn rotated(self, rotation: Quat) -> Sdf {
        self.transformed(rotation, Vec3::ZERO, Vec3::ONE)
    }

    /// `self` minus `cutters` (sharp).
    pub fn minus(self, cutters: Vec<Sdf>) -> Sdf {
        Sdf::Difference {
            base: Box::new(self),
            cutters,
            k: 0.0,
        }
    }

    /// The onion shell of `self`: a wall of thickness `2 * half_thickness`.
    pub fn shell(self, half_thickness: f32) -> Sdf {
        Sdf::Shell {
            inner: Box::new(self),
            half_thickness,
        }
    }

    /// The half-space below the plane `normal . p = offset` (normal is normalised).
    pub fn half_space(normal: Vec3, offset: f32) -> Sdf {
        Sdf::HalfSpace {
            normal: normal.normalize_or(Vec3::Y),
            offset,
        }
    }

    /// The field at `p`.
    pub fn eval(&self, p: Vec3) -> f32 {
        match self {
            Sdf::Sphere { radius } => p.length() - radius,
            Sdf::Box { half } => box_sdf(p, *half),
            Sdf::RoundBox { half, radius } => {
                let r = radius.clamp(0.0, half.min_element());
                box_sdf(p, *half - Vec3::splat(r)) - r
            }
            Sdf::Capsule {
                half_length,
                radius,
            } => {
                let y = p.y - p.y.clamp(-half_length, *half_length);
                Vec3::new(p.x, y, p.z).length() - radius
            }
            Sdf::Cylinder {
                half_height,
                radius,
                rounding,
            } => {
                let rr = rounding.clamp(0.0, radius.min(*half_height));
                let d = Vec2::new(
                    Vec2::new(p.x, p.z).length() - (radius - rr),
                    p.y.abs() - (half_height - rr),
                );
                d.x.max(d.y).min(0.0) + d.max(Vec2::ZERO).length() - rr
            }
            Sdf::RoundCone {
                bottom_radius,
                top_radius,
                height,
            } => {
                let (r1, r2, h) = (*bottom_radius, *top_radius, *height);
                let q = Vec2::new(Vec2::new(p.x, p.z).length(), p.y + 0.5 * h);
                let b = ((r1 - r2) / h).clamp(-0.999, 0.999);
                let a = (1.0 - b * b).sqrt();
                let k = q.dot(Vec2::new(-b, a));
                if k < 0.0 {
                    q.length() - r1
                } else if k > a * h {
                    (q - Vec2::new(0.0, h)).length() - r2
                } else {
                    q.dot(Vec2::new(a, b)) - r1
                }
            }
            Sdf::Torus {
                major,
                minor,
                cross_power,
            } => {
                let q = Vec2::new(Vec2::new(p.x, p.z).length() - major, p.y);
                lp_norm(q, *cross_power) - minor
            }
            Sdf::Superquadric(s) => s.eval(p),
            Sdf::HalfSpace { normal, offset } => normal.dot(p) - offset,
            Sdf::Transform(t) => t.eval(p),
            Sdf::Union(children) => children.iter().fold(f32::INFINITY, |d, c| d.min(c.eval(p))),
            Sdf::SmoothUnion { children, k } => children
                .iter()
                .fold(f32::INFINITY, |d, c| smin(d, c.eval(p), *k)),
            Sdf::Intersection(children) => children
                .iter()
                .fold(f32::NEG_INFINITY, |d, c| d.max(c.eval(p))),
            Sdf::Difference { base, cutters, k } => cutters.iter().fold(base.eval(p), |d, c| {
                if *k > 0.0 {
                    smax(d, -c.eval(p), *k)
                } else {
                    d.max(-c.eval(p))
                }
            }),
            Sdf::Shell {
                inner,
                half_thickness,
            } => inner.eval(p).abs() - half_thickness,
            Sdf::Displace {
                inner,
                noise,
                amplitude,
            } => inner.eval(p) + amplitude * noise.eval(p),
        }
    }

    /// A factor `L` with `|eval(p)| <= L * distance(p, surface)` for every
    /// `p` (1 for exact SDFs and 1-Lipschitz compositions of them; it is also
    /// a Lipschitz bound for everything but superquadric interiors). The
    /// mesher uses it to skip regions that contain no surface.
    pub fn lipschitz(&self) -> f32 {
        match self {
            Sdf::Superquadric(s) => s.bound(),
            Sdf::Transform(t) => t.inner.lipschitz(),
            Sdf::Shell { inner, .. } => inner.lipschitz(),
            Sdf::Union(c) | Sdf::Intersection(c) | Sdf::SmoothUnion { children: c, .. } => {
                c.iter().map(Sdf::lipschitz).fold(1.0, f32::max)
            }
            Sdf::Difference { base, cutters, .. } => cutters
                .iter()
                .map(Sdf::lipschitz)
                .fold(base.lipschitz(), f32::max),
            Sdf::Displace {
                inner,
                noise,
                amplitude,
            } => inner.lipschitz() + amplitude.abs() * noise.lipschitz(),
            _ => 1.0,
        }
    }

    /// A conservative axis-aligned box around the inside (`eval < 0`);
    /// infinite for unbounded fields (a half-space).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        const INF: Vec3 = Vec3::splat(f32::INFINITY);
        match self {
            Sdf::Sphere { radius } => (Vec3::splat(-radius), Vec3::splat(*radius)),
            Sdf::Box { half } | Sdf::RoundBox { half, .. } => (-*half, *half),
            Sdf::Capsule {
                half_length,
                radius,
            } => {
                let e = Vec3::new(*radius, half_length + radius, *radius);
                (-e, e)
            }
            Sdf::Cylinder {
                half_height,
                radius,
                ..
            } => {
                let e = Vec3::new(*radius, *half_height, *radius);
                (-e, e)
            }
            Sdf::RoundCone {
                bottom_radius,
                top_radius,
                height,
            } => {
                let m = bottom_radius.max(*top_radius);
                (
                    Vec3::new(-m, -0.5 * height - bottom_radius, -m),
                    Vec3::new(m, 0.5 * height + top_radius, m),
                )
            }
            Sdf::Torus { major, minor, .. } => {
                let e = Vec3::new(major + minor, *minor, major + minor);
                (-e, e)
            }
            Sdf::Superquadric(s) => (-s.radii, s.radii),
            Sdf::HalfSpace { .. } => (-INF, INF),
            Sdf::Transform(t) => t.bounds(),
            Sdf::Union(c) => union_bounds(c, 0.0),
            Sdf::SmoothUnion { children, k } => union_bounds(children, *k),
            Sdf::Intersection(c) => c.iter().fold((-INF, INF), |(lo, hi), c| {
                let (a, b) = c.bounds();
                (lo.max(a), hi.min(b))
            }),
            Sdf::Difference { base, .. } => base.bounds(),
            Sdf::Shell {
                inner,
                half_thickness,
            } => expand(inner.bounds(), 2.0 * half_thickness),
            Sdf::Displace {
                inner, amplitude, ..
            } => expand(inner.bounds(), 2.0 * amplitude.abs()),
        }
    }

    /// Gradient by central differences on a tetrahedron (4 evaluations).
    pub fn gradient(&self, p: Vec3, eps: f32) -> Vec3 {
        const K: [Vec3; 4] = [
            Vec3::new(1.0, -1.0, -1.0),
            Vec3::new(-1.0, -1.0, 1.0),
            Vec3::new(-1.0, 1.0, -1.0),
            Vec3::new(1.0, 1.0, 1.0),
        ];
        K.iter().map(|&k| k * self.eval(p + k * eps)).sum::<Vec3>() / (4.0 * eps)
    }
}

fn expand((lo, hi): (Vec3, Vec3), by: f32) -> (Vec3, Vec3) {
    (lo - Vec3::splat(by), hi + Vec3::splat(by))
}

fn union_bounds(children: &[Sdf], k: f32) -> (Vec3, Vec3) {
    let b = children.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), c| {
            let (a, b) = c.bounds();
            (lo.min(a), hi.max(b))
        },
    );
    // A smooth union can bulge by k/4 beyond the children; pad generously.
    expand(b, k)
}

fn box_sdf(p: Vec3, half: Vec3) -> f32 {
    let q = p.abs() - half;
    q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
}

/// L^p norm (p >= 2) of a 2-vector, computed without overflow.
fn lp_norm(q: Vec2, p: f32) -> f32 {
    if p <= 2.0 {
        return q.length();
    }
    let a = q.abs();
    let m = a.max_element();
    if m <= 0.0 {
        return 0.0;
    }
    let u = a / m;
    m * (u.x.powf(p) + u.y.powf(p)).powf(1.0 / p)
}

/// Polynomial smooth minimum (Quilez): `min(a, b)` minus at most `k/4`,
/// 1-Lipschitz when `a` and `b` are.
pub fn smin(a: f32, b: f32, k: f32) -> f32 {
    if k <= 0.0 {
        return a.min(b);
    }
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - h * h * k * 0.25
}

/// Polynomial smooth maximum: `-smin(-a, -b, k)`.
pub fn smax(a: f32, b: f32, k: f32) -> f32 {
    -smin(-a, -b, k)
}

/// A superellipsoid `((|x/a|^(2/e2) + |z/c|^(2/e2))^(e2/e1) + |y/b|^(2/e1)) = 1`
/// with radii `(a, b, c)`, exponent `e1` along +Y and `e2` in the XZ plane.
/// Exponents are clamped to [0.1, 2] (convex: small = boxy, 1 = ellipsoid,
/// 2 = double cone / octahedron). The field is the first-order distance
/// estimate `(g - 1) / |grad g|` of the gauge `g` (homogeneous of degree 1,
/// `g = 1` on the surface), with an analytic gradient. Because `g` is convex,
/// outside this never exceeds the true distance; inside it may, by at most
/// the ratio of the largest to the smallest radius of the shape (`bound`).
/// `inner` scaled by `scale` (per axis), then rotated, then translated.
/// Non-uniform scales are handled conservatively: `d(S^-1 R^-1 (p - t)) * min(S)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Transformed {
    pub inner: Sdf,
    pub rotation: Quat,
    pub translation: Vec3,
    pub scale: Vec3,
}

impl Transformed {
    fn eval(&self, p: Vec3) -> f32 {
        let local = (self.rotation.inverse() * (p - self.translation)) / self.scale;
        self.inner.eval(local) * self.scale.min_element()
    }

    /// The box around the transformed corners of `inner`'s box.
    fn bounds(&self) -> (Vec3, Vec3) {
        const INF: Vec3 = Vec3::splat(f32::INFINITY);
        let (a, b) = self.inner.bounds();
        if !(a.is_finite() && b.is_finite()) {
            return (-INF, INF);
        }
        let mut lo = INF;
        let mut hi = -INF;
        for c in 0..8 {
            let corner = Vec3::new(
                if c & 1 == 0 { a.x } else { b.x },
                if c & 2 == 0 { a.y } else { b.y },
                if c & 4 == 0 { a.z } else { b.z },
            );
            let w = self.rotation * (corner * self.scale) + self.translation;
            lo = lo.min(w);
            hi = hi.max(w);
        }
        (lo, hi)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Superquadric {
    pub radii: Vec3,
    pub e1: f32,
    pub e2: f32,
    /// `max radius / inradius` (measured over directions): `|f| <= bound * distance`.
    bound: f32,
    /// Inradius (the value at the centre).
    inradius: f32,
}

impl Superquadric {
    pub fn new(radii: Vec3, e1: f32, e2: f32) -> Superquadric {
        let mut s = Superquadric {
            radii: radii.max(Vec3::splat(1e-4)),
            e1: e1.clamp(0.1, 2.0),
            e2: e2.clamp(0.1, 2.0),
            bound: 1.0,
            inradius: 1.0,
        };
        // radius along direction u is 1 / g(u); sample one octant (symmetry)
        const N: u32 = 24;
        let (mut r_min, mut r_max) = (f32::INFINITY, 0.0f32);
        for i in 0..=N {
            for j in 0..=N {
                let th = i as f32 / N as f32 * 0.5 * PI;
                let ph = j as f32 / N as f32 * 0.5 * PI;
                let u = Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin());
                let g = s.gauge(u).0;
                if g > 0.0 {
                    r_min = r_min.min(1.0 / g);
                    r_max = r_max.max(1.0 / g);
                }
            }
        }
        // the sampled minimum is slightly above the true one
        s.inradius = 0.97 * r_min;
        s.bound = (r_max / s.inradius).max(1.0);
        s
    }

    /// `|eval(p)| <= bound() * distance(p, surface)` everywhere.
    pub fn bound(&self) -> f32 {
        self.bound
    }

    /// The gauge `g(p)` and its gradient (world units).
    pub fn gauge(&self, p: Vec3) -> (f32, Vec3) {
        let r = self.radii.as_dvec3();
        let pd = p.as_dvec3();
        let q = pd.abs() / r;
        let m = q.max_element();
        if !m.is_finite() || m <= 1e-30 {
            return (0.0, Vec3::ZERO);
        }
        let u = q / m;
        let (e1, e2) = (self.e1 as f64, self.e2 as f64);
        let (a1, a2) = (2.0 / e1, 2.0 / e2);
        let x = u.x.powf(a2);
        let z = u.z.powf(a2);
        let s = x + z;
        let t = if s > 0.0 { s.powf(e2 / e1) } else { 0.0 };
        let y = u.y.powf(a1);
        let a = t + y;
        let g_unit = a.powf(e1 / 2.0);
        let common = a.powf(e1 / 2.0 - 1.0);
        let dy = common * u.y.powf(a1 - 1.0);
        let (dx, dz) = if s > 1e-280 {
            let c = common * s.powf(e2 / e1 - 1.0);
            (c * u.x.powf(a2 - 1.0), c * u.z.powf(a2 - 1.0))
        } else {
            (0.0, 0.0)
        };
        let sign = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };
        let grad = glam::DVec3::new(dx * sign(pd.x), dy * sign(pd.y), dz * sign(pd.z)) / r;
        ((m * g_unit) as f32, grad.as_vec3())
    }

    pub fn eval(&self, p: Vec3) -> f32 {
        let (g, grad) = self.gauge(p);
        let gl = grad.length();
        if g <= 0.0 || !gl.is_finite() || gl <= 1e-12 {
            return -self.inradius;
        }
        (g - 1.0) / gl
    }
}

/// The point where the ray from the origin along `dir` leaves the inside of
/// `sdf` (the origin must be inside), searched up to distance `max`.
pub(super) fn surface_point(sdf: &Sdf, dir: Vec3, max: f32) -> Vec3 {
    const STEPS: u32 = 96;
    let mut t0 = 0.0;
    let mut t1 = max;
    for s in 1..=STEPS {
        let t = max * s as f32 / STEPS as f32;
        if sdf.eval(dir * t) >= 0.0 {
            t1 = t;
            break;
        }
        t0 = t;
    }
    for _ in 0..30 {
        let m = 0.5 * (t0 + t1);
        if sdf.eval(dir * m) >= 0.0 {
            t1 = m;
        } else {
            t0 = m;
        }
    }
    dir * (0.5 * (t0 + t1))
}
