//! Procedural training shapes for the baker (`--procedural N`).
//!
//! Every shape is a signed distance field (SDF) built from a small toolkit
//! (primitives, CSG, smooth blends, shells, noise displacement, transforms),
//! drawn at random from `(index, seed)`, and meshed by a marching-cubes
//! variant whose output is a closed, consistently oriented 2-manifold *by
//! construction*, whatever values the grid holds:
//!
//! * every cell face is contoured from its own four corner values only
//!   (sign runs, and the asymptotic decider on ambiguous faces, evaluated
//!   with commutative products so both cells sharing the face agree bit for
//!   bit), so neighbouring cells always produce the same boundary segments;
//! * the segments of a cell are chained into loops (each crossed edge has one
//!   incoming and one outgoing segment) and each loop is triangulated either
//!   as a fan whose diagonals join edges that share no cube face (so no other
//!   cell can produce the same edge) or around a new centre vertex;
//! * vertices live on grid edges and are shared through a map keyed by the
//!   grid edge (welding), grid values within 2% of a cell of zero are pushed
//!   off zero and the grid boundary is forced outside, so there are no
//!   zero-length edges, no zero-area triangles and no holes at the border.
//!
//! The shape kinds, their parameter distributions, the mesher and what the
//! tests check are described in `docs/procedural-shapes.md`.

use std::collections::HashMap;
use std::f32::consts::PI;
use std::fmt;
use std::hash::{BuildHasherDefault, Hasher};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::{Quat, Vec2, Vec3};

use crate::scene::animation::{normalisation, vertex_normals};
use crate::scene::TriMesh;
use crate::util::rng::Pcg32;

// ---------------------------------------------------------------------------
// Public API: kinds, options, generate
// ---------------------------------------------------------------------------

/// The families of procedural shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ShapeKind {
    /// One superellipsoid (boxy, round or pointy; exponents in [0.2, 2]).
    Superquadric,
    /// A torus (round or square tube, possibly elliptic) or 2-3 fused tori (genus 2-3).
    Torus,
    /// Sharp or smooth union of 2-5 random primitives.
    Union,
    /// A body with drilled holes, slots (crevices), pockets, grooves and bites cut out.
    Difference,
    /// A displaced ellipsoid or metaball cluster (smooth fBm value noise).
    Blob,
    /// A thin-walled hollow body with one opening (bowl, cup, porthole).
    Shell,
    /// A body (or a mug) with 1-3 torus handles attached (genus >= 1).
    Handles,
}

impl ShapeKind {
    /// Every kind, in declaration order.
    pub const ALL: [ShapeKind; 7] = [
        ShapeKind::Superquadric,
        ShapeKind::Torus,
        ShapeKind::Union,
        ShapeKind::Difference,
        ShapeKind::Blob,
        ShapeKind::Shell,
        ShapeKind::Handles,
    ];

    /// Lower-case name used in shape names.
    pub fn slug(self) -> &'static str {
        match self {
            ShapeKind::Superquadric => "superquadric",
            ShapeKind::Torus => "torus",
            ShapeKind::Union => "union",
            ShapeKind::Difference => "difference",
            ShapeKind::Blob => "blob",
            ShapeKind::Shell => "shell",
            ShapeKind::Handles => "handles",
        }
    }
}

impl fmt::Display for ShapeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.slug())
    }
}

/// Number of consecutive indices over which [`KIND_MIX`] holds exactly.
pub const KIND_BLOCK: u64 = 20;

/// The kind mix: each aligned block of [`KIND_BLOCK`] indices
/// (`20b .. 20b + 19`) holds exactly these counts, in an order shuffled per
/// block from the seed. Concavities, crevices, holes and thin parts
/// (difference, shell, handles, torus) get 12 of the 20 slots.
pub const KIND_MIX: [(ShapeKind, u32); 7] = [
    (ShapeKind::Superquadric, 2),
    (ShapeKind::Torus, 2),
    (ShapeKind::Union, 3),
    (ShapeKind::Difference, 4),
    (ShapeKind::Blob, 3),
    (ShapeKind::Shell, 4),
    (ShapeKind::Handles, 2),
];

/// Default marching-cubes resolution (cells along the longest side).
pub const DEFAULT_RESOLUTION: u32 = 48;

/// Thin walls, slots and tubes are never thinner than this many grid cells
/// at the resolution the shape is meshed at (so they are never perforated).
pub const MIN_FEATURE_CELLS: f32 = 2.5;

/// Convex edges of boxes and cylinders, and the rims of cuts, are rounded
/// by at least this many grid cells (so marching cubes resolves them).
pub const MIN_ROUND_CELLS: f32 = 1.5;

/// Meshing options.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Marching-cubes cells along the longest side of the shape's bounding box.
    pub resolution: u32,
    /// If a shape meshes to fewer triangles, it is re-meshed finer.
    pub min_triangles: usize,
    /// If a shape meshes to more triangles, it is re-meshed coarser.
    pub max_triangles: usize,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            resolution: DEFAULT_RESOLUTION,
            min_triangles: 5_000,
            max_triangles: 30_000,
        }
    }
}

/// One generated shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ProceduralShape {
    /// `proc-<index:06>-<kind>-<variant>`, e.g. `proc-000017-torus-fused2`.
    pub name: String,
    pub kind: ShapeKind,
    /// Normalised (largest bounding-box side 1, centred on x = z = 0, lowest
    /// point at y = 0), closed, outward-oriented, with unit vertex normals.
    pub mesh: TriMesh,
}

/// The shape for `index` under `seed` with the default [`Options`].
pub fn generate(index: u64, seed: u64) -> ProceduralShape {
    generate_with(index, seed, &Options::default())
}

/// The shape for `index` under `seed`. Deterministic in `(index, seed,
/// options)`. The resolution is adapted (up to a few re-meshes) so that the
/// triangle count lands in `[min_triangles, max_triangles]`.
pub fn generate_with(index: u64, seed: u64, options: &Options) -> ProceduralShape {
    let kind = kind_for(index, seed);
    let (lo_t, hi_t) = (
        options.min_triangles.min(options.max_triangles),
        options.max_triangles.max(options.min_triangles),
    );
    let mut resolution = options.resolution.clamp(MIN_RESOLUTION, MAX_RESOLUTION);
    let mut best: Option<(usize, TriMesh, &'static str)> = None;
    let mut tried = Vec::new();
    for _ in 0..MAX_ATTEMPTS {
        tried.push(resolution);
        let (built, mesh) = build_and_mesh(kind, index, seed, resolution);
        let n = mesh.triangle_count();
        let clean = analyse(&mesh).is_clean();
        let miss = if !clean {
            usize::MAX
        } else if n < lo_t {
            lo_t - n
        } else {
            n.saturating_sub(hi_t)
        };
        if best.as_ref().is_none_or(|b| miss < b.0) {
            best = Some((miss, mesh, built.variant));
        }
        if miss == 0 {
            break;
        }
        let target = if !clean || n == 0 {
            // Should not happen (the mesher is closed by construction); try a neighbour.
            resolution as f32 + 1.0
        } else if n < lo_t {
            resolution as f32 * ((lo_t as f32 * 1.08) / n as f32).sqrt()
        } else {
            resolution as f32 * ((hi_t as f32 * 0.92) / n as f32).sqrt()
        };
        let mut next = target
            .round()
            .clamp(MIN_RESOLUTION as f32, MAX_RESOLUTION as f32) as u32;
        if next == resolution {
            next = if n < lo_t {
                resolution + 1
            } else {
                resolution - 1
            };
            next = next.clamp(MIN_RESOLUTION, MAX_RESOLUTION);
        }
        if tried.contains(&next) {
            break;
        }
        resolution = next;
    }
    let (_, mesh, variant) = best.expect("at least one attempt");
    ProceduralShape {
        name: format!("proc-{index:06}-{}-{variant}", kind.slug()),
        kind,
        mesh,
    }
}

/// The kind of shape `index` gets under `seed` (cheap: no meshing).
pub fn kind_for(index: u64, seed: u64) -> ShapeKind {
    let block = index / KIND_BLOCK;
    let mut slots = Vec::with_capacity(KIND_BLOCK as usize);
    for (kind, count) in KIND_MIX {
        slots.extend(std::iter::repeat_n(kind, count as usize));
    }
    debug_assert_eq!(slots.len() as u64, KIND_BLOCK);
    let mut rng = Pcg32::new(mix64(seed ^ 0x6b1d_5eed_c0ff_ee11), block);
    for i in (1..slots.len()).rev() {
        let j = ((rng.next_u32() as u64 * (i as u64 + 1)) >> 32) as usize;
        slots.swap(i, j);
    }
    slots[(index % KIND_BLOCK) as usize]
}

/// Write the shapes `0..count` under `seed` as OBJ files `<name>.obj` into
/// `dir` (for inspection). Returns the paths written.
pub fn write_examples(
    dir: &Path,
    count: u64,
    seed: u64,
    options: &Options,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for index in 0..count {
        let shape = generate_with(index, seed, options);
        let path = dir.join(format!("{}.obj", shape.name));
        write_obj(&shape.mesh, &path)?;
        out.push(path);
    }
    Ok(out)
}

/// Write one mesh as OBJ (`v`, `vn`, `f a//a b//b c//c`), atomically.
pub fn write_obj(mesh: &TriMesh, path: &Path) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(mesh.positions.len() * 64 + mesh.indices.len() * 8);
    s.push_str("# deeplight procedural shape\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for n in &mesh.normals {
        let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
    }
    let with_normals = mesh.normals.len() == mesh.positions.len();
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [t[0] + 1, t[1] + 1, t[2] + 1];
        if with_normals {
            let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
        } else {
            let _ = writeln!(s, "f {a} {b} {c}");
        }
    }
    crate::util::atomic_write(path, |tmp| {
        std::fs::write(tmp, s.as_bytes())
            .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", path.display()))
    })
}

const MIN_RESOLUTION: u32 = 8;
const MAX_RESOLUTION: u32 = 400;
const MAX_ATTEMPTS: usize = 5;

/// Build the SDF for `(kind, index, seed)` so that its thin features are at
/// least [`MIN_FEATURE_CELLS`] cells of the grid it will be meshed on, mesh
/// it, keep the largest component and normalise.
fn build_and_mesh(kind: ShapeKind, index: u64, seed: u64, resolution: u32) -> (Built, TriMesh) {
    // The cell size depends on the bounds, which depend (slightly) on the
    // feature sizes: start from a nominal extent and correct once or twice.
    let mut cell = 2.2 / resolution as f32;
    let mut result = None;
    for _ in 0..3 {
        let mut draw = Draw::new(index, seed);
        let built = build(
            kind,
            &mut draw,
            &Ctx {
                min_thick: MIN_FEATURE_CELLS * cell,
                min_round: MIN_ROUND_CELLS * cell,
            },
        );
        let frame = GridFrame::new(&built.sdf, resolution);
        let ok = frame.as_ref().is_none_or(|f| f.h <= cell * 1.0005);
        let h = frame.as_ref().map_or(cell, |f| f.h);
        result = Some((built, frame));
        if ok {
            break;
        }
        cell = h * 1.04;
    }
    let (built, frame) = result.expect("built");
    let mesh = match frame {
        Some(frame) => {
            let raw = frame.mesh(&built.sdf);
            let mut mesh = keep_largest_component(raw);
            if let Some((s, t)) = normalisation(&mesh.positions) {
                for p in &mut mesh.positions {
                    *p = *p * s + t;
                }
            }
            mesh
        }
        None => TriMesh::default(),
    };
    (built, mesh)
}

// ---------------------------------------------------------------------------
// Randomness
// ---------------------------------------------------------------------------

fn mix64(mut x: u64) -> u64 {
    // splitmix64 finaliser
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// Parameter draws for one shape.
struct Draw {
    rng: Pcg32,
}

impl Draw {
    fn new(index: u64, seed: u64) -> Draw {
        Draw {
            rng: Pcg32::new(mix64(seed ^ mix64(index ^ 0x632b_e59b_d9b4_e019)), index),
        }
    }

    fn unit(&mut self) -> f32 {
        self.rng.next_f32()
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in `lo..=hi`.
    fn int(&mut self, lo: u32, hi: u32) -> u32 {
        let span = (hi - lo) as u64 + 1;
        lo + ((self.rng.next_u32() as u64 * span) >> 32) as u32
    }

    fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }

    fn weighted(&mut self, weights: &[f32]) -> usize {
        let total: f32 = weights.iter().sum();
        let mut x = self.unit() * total;
        for (i, &w) in weights.iter().enumerate() {
            if x < w {
                return i;
            }
            x -= w;
        }
        weights.len() - 1
    }

    /// Uniform on the unit sphere.
    fn direction(&mut self) -> Vec3 {
        let z = 2.0 * self.unit() - 1.0;
        let phi = 2.0 * PI * self.unit();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), z, r * phi.sin())
    }

    /// Uniform random rotation (Shoemake).
    fn rotation(&mut self) -> Quat {
        let (u1, u2, u3) = (self.unit(), self.unit(), self.unit());
        let a = (1.0 - u1).sqrt();
        let b = u1.sqrt();
        let (t2, t3) = (2.0 * PI * u2, 2.0 * PI * u3);
        Quat::from_xyzw(a * t2.sin(), a * t2.cos(), b * t3.sin(), b * t3.cos()).normalize()
    }

    /// A random unit vector perpendicular to the unit vector `n`.
    fn perpendicular(&mut self, n: Vec3) -> Vec3 {
        let (a, b) = n.any_orthonormal_pair();
        let t = 2.0 * PI * self.unit();
        a * t.cos() + b * t.sin()
    }

    /// `(1, u, v)` with `u, v` uniform in `[lo, 1]`, in a random order.
    fn aspect(&mut self, lo: f32) -> Vec3 {
        let v = Vec3::new(1.0, self.range(lo, 1.0), self.range(lo, 1.0));
        self.permuted(v)
    }

    /// `v` with its components in a random order.
    fn permuted(&mut self, v: Vec3) -> Vec3 {
        let mut c = v.to_array();
        for i in (1..3).rev() {
            let j = self.int(0, i as u32) as usize;
            c.swap(i, j);
        }
        Vec3::from_array(c)
    }
}

// ---------------------------------------------------------------------------
// Signed distance fields
// ---------------------------------------------------------------------------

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
    /// `inner` scaled by `scale` (per axis), then rotated, then translated.
    /// Non-uniform scales are handled conservatively: `d(S^-1 R^-1 (p - t)) * min(S)`.
    Transform {
        inner: Box<Sdf>,
        rotation: Quat,
        translation: Vec3,
        scale: Vec3,
    },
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
        Sdf::Transform {
            inner: Box::new(self),
            rotation,
            translation,
            scale: scale.max(Vec3::splat(1e-6)),
        }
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
            Sdf::Transform {
                inner,
                rotation,
                translation,
                scale,
            } => {
                let local = (rotation.inverse() * (p - *translation)) / *scale;
                inner.eval(local) * scale.min_element()
            }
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
            Sdf::Transform { inner, .. } | Sdf::Shell { inner, .. } => inner.lipschitz(),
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
            Sdf::Transform {
                inner,
                rotation,
                translation,
                scale,
            } => {
                let (a, b) = inner.bounds();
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
                    let w = *rotation * (corner * *scale) + *translation;
                    lo = lo.min(w);
                    hi = hi.max(w);
                }
                (lo, hi)
            }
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

/// Smooth fractal value noise in [-1, 1]: `octaves` octaves of trilinearly
/// interpolated lattice values (quintic fade), frequency doubling and
/// amplitude times `gain` per octave, normalised by the sum of amplitudes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Noise {
    pub seed: u32,
    pub frequency: f32,
    pub octaves: u32,
    pub gain: f32,
}

impl Noise {
    pub fn eval(&self, p: Vec3) -> f32 {
        let mut sum = 0.0;
        let mut norm = 0.0;
        let mut amp = 1.0;
        let mut freq = self.frequency;
        for o in 0..self.octaves.max(1) {
            let seed = self.seed.wrapping_add(o.wrapping_mul(0x9e37_79b9));
            let offset = Vec3::new(17.31, 5.77, 11.13) * o as f32;
            sum += amp * value_noise(seed, p * freq + offset);
            norm += amp;
            amp *= self.gain;
            freq *= 2.0;
        }
        sum / norm
    }

    /// Upper bound of the gradient magnitude: per octave at most
    /// `2 * 15/8 * sqrt(3) * frequency` (the fade's steepest slope on a
    /// lattice step of at most 2).
    pub fn lipschitz(&self) -> f32 {
        let mut sum = 0.0;
        let mut norm = 0.0;
        let mut amp = 1.0;
        let mut freq = self.frequency;
        for _ in 0..self.octaves.max(1) {
            sum += amp * freq;
            norm += amp;
            amp *= self.gain;
            freq *= 2.0;
        }
        2.0 * 1.875 * 3f32.sqrt() * sum / norm
    }
}

fn hash3(seed: u32, x: i32, y: i32, z: i32) -> u32 {
    let mut h = seed
        ^ (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ (z as u32).wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^ (h >> 16)
}

fn lattice(seed: u32, x: i32, y: i32, z: i32) -> f32 {
    (hash3(seed, x, y, z) >> 8) as f32 * (2.0 / 16_777_215.0) - 1.0
}

fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

fn value_noise(seed: u32, p: Vec3) -> f32 {
    let f = p.floor();
    let (x, y, z) = (f.x as i32, f.y as i32, f.z as i32);
    let t = p - f;
    let (u, v, w) = (fade(t.x), fade(t.y), fade(t.z));
    let l = |dx, dy, dz| lattice(seed, x + dx, y + dy, z + dz);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = lerp(l(0, 0, 0), l(1, 0, 0), u);
    let x10 = lerp(l(0, 1, 0), l(1, 1, 0), u);
    let x01 = lerp(l(0, 0, 1), l(1, 0, 1), u);
    let x11 = lerp(l(0, 1, 1), l(1, 1, 1), u);
    lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
}

/// The point where the ray from the origin along `dir` leaves the inside of
/// `sdf` (the origin must be inside), searched up to distance `max`.
fn surface_point(sdf: &Sdf, dir: Vec3, max: f32) -> Vec3 {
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

// ---------------------------------------------------------------------------
// Shape builders
// ---------------------------------------------------------------------------

struct Ctx {
    /// Minimum thickness of walls, slots and tubes (canonical units).
    min_thick: f32,
    /// Minimum rounding of convex edges and cut rims, so that marching cubes
    /// resolves them (sharp edges alias into saw teeth).
    min_round: f32,
}

struct Built {
    sdf: Sdf,
    variant: &'static str,
}

fn build(kind: ShapeKind, d: &mut Draw, ctx: &Ctx) -> Built {
    match kind {
        ShapeKind::Superquadric => build_superquadric(d, ctx),
        ShapeKind::Torus => build_torus(d, ctx),
        ShapeKind::Union => build_union(d, ctx),
        ShapeKind::Difference => build_difference(d, ctx),
        ShapeKind::Blob => build_blob(d, ctx),
        ShapeKind::Shell => build_shell(d, ctx),
        ShapeKind::Handles => build_handles(d, ctx),
    }
}

fn draw_exponent(d: &mut Draw) -> f32 {
    match d.weighted(&[0.35, 0.35, 0.3]) {
        0 => d.range(0.2, 0.6),
        1 => d.range(0.6, 1.3),
        _ => d.range(1.3, 2.0),
    }
}

fn build_superquadric(d: &mut Draw, ctx: &Ctx) -> Built {
    let radii = d.aspect(0.35).max(Vec3::splat(ctx.min_thick));
    let e1 = draw_exponent(d);
    let e2 = draw_exponent(d);
    let variant = if e1.min(e2) < 0.6 {
        "boxy"
    } else if e1.max(e2) > 1.3 {
        "pointy"
    } else {
        "round"
    };
    Built {
        sdf: Sdf::superquadric(radii, e1, e2).rotated(d.rotation()),
        variant,
    }
}

fn build_torus(d: &mut Draw, ctx: &Ctx) -> Built {
    let tube_min = 0.75 * ctx.min_thick;
    match d.weighted(&[0.4, 0.2, 0.4]) {
        v @ (0 | 1) => {
            let (minor, power) = if v == 0 {
                (d.range(0.15, 0.5), 2.0)
            } else {
                (d.range(0.15, 0.4), d.range(3.0, 6.0))
            };
            let scale = if d.chance(0.5) {
                Vec3::new(1.0, d.range(0.75, 1.4), d.range(0.6, 1.0))
            } else {
                Vec3::ONE
            };
            let minor = minor.max(tube_min / scale.min_element());
            let torus = Sdf::Torus {
                major: 1.0,
                minor,
                cross_power: power,
            };
            Built {
                sdf: torus.transformed(d.rotation(), Vec3::ZERO, scale),
                variant: if v == 0 { "ring" } else { "square" },
            }
        }
        _ => {
            let n = if d.chance(0.6) { 2 } else { 3 };
            let mut rings = Vec::new();
            let mut centre = Vec3::ZERO;
            let mut prev_major = 0.0;
            for i in 0..n {
                let major = d.range(0.55, 0.8);
                let minor = d.range(0.14, 0.26).max(tube_min);
                if i > 0 {
                    let overlap = d.range(0.3, 1.2) * minor;
                    let angle = d.range(-0.5, 0.5);
                    centre +=
                        Vec3::new(angle.cos(), 0.0, angle.sin()) * (prev_major + major - overlap);
                }
                let tilt = Quat::from_rotation_x(d.range(-0.35, 0.35));
                rings.push((major, minor, centre, tilt));
                prev_major = major;
            }
            let mean = rings.iter().map(|r| r.2).sum::<Vec3>() / n as f32;
            let children = rings
                .into_iter()
                .map(|(major, minor, c, tilt)| {
                    Sdf::torus(major, minor).transformed(tilt, c - mean, Vec3::ONE)
                })
                .collect();
            let k = d.range(0.05, 0.15);
            Built {
                sdf: Sdf::SmoothUnion { children, k }.rotated(d.rotation()),
                variant: if n == 2 { "fused2" } else { "fused3" },
            }
        }
    }
}

/// A random primitive of about `size` (radius), centred at the origin, axis-aligned.
fn random_primitive(d: &mut Draw, size: f32, ctx: &Ctx, allow_torus: bool) -> Sdf {
    let t = ctx.min_thick * 0.5;
    let weights = [
        1.0,
        1.0,
        1.2,
        1.0,
        1.0,
        0.8,
        1.2,
        if allow_torus { 0.8 } else { 0.0 },
    ];
    match d.weighted(&weights) {
        0 => Sdf::Sphere { radius: size },
        1 | 2 => {
            let half = d.aspect(0.4) * size;
            let half = half.max(Vec3::splat(t));
            let radius = if d.chance(0.4) {
                0.0
            } else {
                d.range(0.1, 0.5) * half.min_element()
            };
            Sdf::RoundBox {
                half,
                radius: radius.max(ctx.min_round),
            }
        }
        3 => Sdf::Capsule {
            half_length: size * d.range(0.3, 0.8),
            radius: (size * d.range(0.25, 0.5)).max(t),
        },
        4 => {
            let radius = (size * d.range(0.35, 0.8)).max(t);
            Sdf::Cylinder {
                half_height: (size * d.range(0.4, 1.0)).max(t),
                radius,
                rounding: (radius * d.range(0.0, 0.3)).max(ctx.min_round),
            }
        }
        5 => {
            let bottom = size * d.range(0.3, 0.6);
            let top = (size * d.range(0.1, 0.4)).max(t);
            Sdf::RoundCone {
                bottom_radius: bottom,
                top_radius: top,
                height: (size * d.range(0.8, 1.6)).max((bottom - top).abs() * 1.2),
            }
        }
        6 => {
            let radii = d.aspect(0.45) * size;
            Sdf::superquadric(
                radii.max(Vec3::splat(t)),
                draw_exponent(d),
                draw_exponent(d),
            )
        }
        _ => {
            let major = size * d.range(0.6, 0.85);
            Sdf::Torus {
                major,
                minor: (major * d.range(0.2, 0.45)).max(0.75 * ctx.min_thick),
                cross_power: if d.chance(0.7) {
                    2.0
                } else {
                    d.range(2.5, 5.0)
                },
            }
        }
    }
}

/// Random non-uniform scale (half of the time).
fn random_scale(d: &mut Draw) -> Vec3 {
    if d.chance(0.5) {
        Vec3::new(d.range(0.7, 1.3), d.range(0.7, 1.3), d.range(0.7, 1.3))
    } else {
        Vec3::ONE
    }
}

/// A connected cluster of `n` random primitives: the first at the origin
/// (size `first`), each next one overlapping an earlier one.
fn cluster(d: &mut Draw, ctx: &Ctx, n: u32, first: (f32, f32), rest: (f32, f32)) -> Vec<Sdf> {
    let mut parts: Vec<Sdf> = Vec::new();
    let mut anchors: Vec<(Vec3, f32)> = Vec::new();
    for i in 0..n {
        let size = if i == 0 {
            d.range(first.0, first.1)
        } else {
            d.range(rest.0, rest.1)
        };
        let prim = random_primitive(d, size, ctx, true);
        let rotation = d.rotation();
        let scale = random_scale(d);
        let mut pos = Vec3::ZERO;
        if i > 0 {
            let (c, r) = anchors[d.int(0, anchors.len() as u32 - 1) as usize];
            pos = c + d.direction() * r * d.range(0.5, 1.0);
            let current = Sdf::Union(parts.clone());
            for _ in 0..6 {
                if current.eval(pos) < 0.3 * size {
                    break;
                }
                pos = pos.lerp(c, 0.4);
            }
        }
        parts.push(prim.transformed(rotation, pos, scale));
        anchors.push((pos, size));
    }
    parts
}

fn build_union(d: &mut Draw, ctx: &Ctx) -> Built {
    let n = d.int(2, 5);
    let parts = cluster(d, ctx, n, (0.55, 0.8), (0.25, 0.55));
    if d.chance(0.5) {
        Built {
            sdf: Sdf::Union(parts),
            variant: "sharp",
        }
    } else {
        let k = d.range(0.06, 0.25);
        Built {
            sdf: Sdf::SmoothUnion { children: parts, k },
            variant: "smooth",
        }
    }
}

/// A solid convex body of radius about 1 for shells and handles (origin inside).
fn convex_body(d: &mut Draw, ctx: &Ctx, min_ratio: f32) -> Sdf {
    let t = ctx.min_thick;
    let aspect = |d: &mut Draw| d.aspect(min_ratio);
    match d.weighted(&[1.0, 1.2, 1.0, 1.2, 0.8, 1.0]) {
        0 => Sdf::Sphere {
            radius: d.range(0.85, 1.0),
        },
        1 => Sdf::superquadric(aspect(d), 1.0, 1.0),
        2 => {
            let (e1, e2) = (d.range(0.3, 1.6), d.range(0.3, 1.6));
            Sdf::superquadric(aspect(d), e1, e2)
        }
        3 => {
            let half = aspect(d);
            let radius = (d.range(0.15, 0.5) * half.min_element()).max(t);
            Sdf::RoundBox { half, radius }
        }
        4 => {
            let radius = d.range(min_ratio.max(0.4), 0.7);
            Sdf::Capsule {
                half_length: 1.0 - radius,
                radius,
            }
        }
        _ => {
            let radius = d.range(min_ratio, 1.0);
            let half_height = d.range(min_ratio, 1.0);
            Sdf::Cylinder {
                half_height,
                radius,
                rounding: (d.range(0.05, 0.3) * radius.min(half_height)).max(t),
            }
        }
    }
}

/// A random surface point of `body` (origin inside) and the outward normal there.
fn surface_frame(d: &mut Draw, body: &Sdf) -> (Vec3, Vec3) {
    let u = d.direction();
    let s = surface_point(body, u, 4.0);
    (s, body.gradient(s, 1e-3).normalize_or(u))
}

/// A rotation taking +Y to `n`, spun by a random angle about `n`.
fn frame_rotation(d: &mut Draw, n: Vec3) -> Quat {
    Quat::from_rotation_arc(Vec3::Y, n) * Quat::from_rotation_y(d.range(0.0, 2.0 * PI))
}

fn build_difference(d: &mut Draw, ctx: &Ctx) -> Built {
    // The body: one chunky primitive or two fused ones, containing the origin.
    let body = if d.chance(0.7) {
        let size = d.range(0.8, 1.0);
        let prim = random_primitive(d, size, ctx, false);
        let scale = random_scale(d);
        prim.transformed(d.rotation(), Vec3::ZERO, scale)
    } else {
        Sdf::Union(cluster(d, ctx, 2, (0.7, 0.9), (0.5, 0.7)))
    };
    // Cutter sizes follow the body's half-thickness at its centre, and
    // cutters meet the surface steeply (along its normal, or along the
    // thinnest chord through the centre), so that no sliver of material
    // thinner than a few cells is left with a ragged edge.
    let depth = (-body.eval(Vec3::ZERO)).max(ctx.min_thick);
    let chords: Vec<(Vec3, f32)> = (0..24)
        .map(|_| {
            let u = d.direction();
            let len =
                surface_point(&body, u, 4.0).length() + surface_point(&body, -u, 4.0).length();
            (u, len)
        })
        .collect();
    let thinnest = chords.iter().map(|c| c.1).fold(f32::INFINITY, f32::min);
    let thin: Vec<Vec3> = chords
        .iter()
        .filter(|c| c.1 <= thinnest * 1.25)
        .map(|c| c.0)
        .collect();
    let n = d.int(1, 4);
    let mut cutters = Vec::new();
    let mut first = None;
    for _ in 0..n {
        let mut kind = d.weighted(&[0.3, 0.25, 0.2, 0.1, 0.15]);
        let drill_room = depth - 1.2 * ctx.min_thick;
        if kind == 0 && drill_room < 0.6 * ctx.min_thick {
            kind = 2; // too thin to drill: a pocket instead
        }
        first.get_or_insert(kind);
        let cutter = match kind {
            0 => {
                // drill: a long cylinder along a thin chord, near the centre
                let axis = thin[d.int(0, thin.len() as u32 - 1) as usize];
                let radius = (d.range(0.35, 0.65) * depth)
                    .clamp(0.6 * ctx.min_thick, drill_room.max(0.6 * ctx.min_thick));
                let off = d.perpendicular(axis) * d.unit() * 0.5 * (drill_room - radius).max(0.0);
                Sdf::Cylinder {
                    half_height: 4.0,
                    radius,
                    rounding: 0.0,
                }
                .transformed(
                    Quat::from_rotation_arc(Vec3::Y, axis),
                    off,
                    Vec3::ONE,
                )
            }
            1 => {
                // slot: a thin deep box standing on the surface (a crevice)
                let (s, nrm) = surface_frame(d, &body);
                let half_w = d.range(0.03, 0.09).max(0.55 * ctx.min_thick);
                let half = Vec3::new(half_w, d.range(0.3, 0.8) * depth, d.range(0.4, 1.2));
                Sdf::Box { half }.transformed(frame_rotation(d, nrm), s, Vec3::ONE)
            }
            2 => {
                // pocket: a ball around a surface point (a dimple or cavity)
                let (s, nrm) = surface_frame(d, &body);
                let r = (d.range(0.5, 0.9) * depth).max(ctx.min_thick);
                Sdf::Sphere { radius: r }.translated(s + nrm * d.range(-0.2, 0.3) * r)
            }
            3 => {
                // groove: a band of the surface layer between two parallel planes
                let m = d.direction();
                let band = Sdf::half_space(m, d.range(-0.5, 0.5) * depth)
                    .shell(d.range(0.03, 0.08).max(0.55 * ctx.min_thick));
                let layer = body
                    .clone()
                    .shell((d.range(0.3, 0.6) * depth).max(ctx.min_thick));
                Sdf::Intersection(vec![layer, band])
            }
            _ => {
                // bite: a box into the surface, roughly square to it
                let (s, nrm) = surface_frame(d, &body);
                let half = Vec3::new(
                    d.range(0.2, 0.5),
                    d.range(0.3, 0.8) * depth,
                    d.range(0.2, 0.5),
                );
                let tilt = Quat::from_rotation_x(d.range(-0.4, 0.4));
                Sdf::Box { half }.transformed(frame_rotation(d, nrm) * tilt, s, Vec3::ONE)
            }
        };
        cutters.push(cutter);
    }
    let k = if d.chance(0.3) {
        d.range(0.04, 0.12)
    } else {
        0.0
    }
    .max(ctx.min_thick);
    let variant = match first.unwrap_or(0) {
        _ if n > 2 => "carved",
        0 => "drilled",
        1 => "slotted",
        2 => "pocketed",
        3 => "grooved",
        _ => "bitten",
    };
    Built {
        sdf: Sdf::Difference {
            base: Box::new(body),
            cutters,
            k,
        },
        variant,
    }
}

fn build_blob(d: &mut Draw, _ctx: &Ctx) -> Built {
    let (base, variant) = if d.chance(0.5) {
        let radii = Vec3::new(d.range(0.7, 1.0), d.range(0.6, 1.0), d.range(0.6, 1.0));
        (Sdf::superquadric(radii, 1.0, 1.0), "blob")
    } else {
        let n = d.int(2, 5);
        let mut balls = Vec::new();
        let mut centres: Vec<(Vec3, f32)> = Vec::new();
        for i in 0..n {
            let r = d.range(0.35, 0.6);
            let c = if i == 0 {
                Vec3::ZERO
            } else {
                let (a, ra) = centres[d.int(0, centres.len() as u32 - 1) as usize];
                a + d.direction() * (ra + r) * d.range(0.5, 0.85)
            };
            balls.push(Sdf::Sphere { radius: r }.translated(c));
            centres.push((c, r));
        }
        let k = d.range(0.2, 0.45);
        (Sdf::SmoothUnion { children: balls, k }, "metaball")
    };
    let frequency = d.range(0.8, 2.5);
    let octaves = d.int(1, 3);
    let amplitude = d.range(0.06, 0.2).min(0.3 / frequency);
    let noise = Noise {
        seed: d.rng.next_u32(),
        frequency,
        octaves,
        gain: 0.5,
    };
    Built {
        sdf: Sdf::Displace {
            inner: Box::new(base),
            noise,
            amplitude,
        }
        .rotated(d.rotation()),
        variant,
    }
}

fn build_shell(d: &mut Draw, ctx: &Ctx) -> Built {
    let body = convex_body(d, ctx, 0.55).rotated(d.rotation());
    let w = (0.5 * d.range(0.05, 0.16)).max(0.5 * ctx.min_thick);
    let n = d.direction();
    let exit = surface_point(&body, n, 3.0).length();
    let (cutter, variant) = if d.chance(0.75) {
        // a plane cut: a dish, a bowl or a deep cup
        let c = exit * d.range(-0.3, 0.7);
        (Sdf::half_space(-n, -c), "bowl")
    } else {
        // a round hole through the wall on one side
        let radius = exit * d.range(0.25, 0.45);
        let rot = Quat::from_rotation_arc(Vec3::Y, n);
        let hole = Sdf::Cylinder {
            half_height: 0.5,
            radius,
            rounding: 0.0,
        }
        .transformed(rot, n * exit, Vec3::ONE);
        (hole, "porthole")
    };
    Built {
        sdf: Sdf::Difference {
            base: Box::new(body.shell(w)),
            cutters: vec![cutter],
            k: 0.8 * w,
        },
        variant,
    }
}

fn build_handles(d: &mut Draw, ctx: &Ctx) -> Built {
    let mug = d.chance(0.3);
    // `solid`: the filled body the handles attach to; `body`: what is drawn.
    let (solid, body, count, up) = if mug {
        let radius = d.range(0.55, 0.8);
        let half_height = d.range(0.7, 1.0);
        let solid = Sdf::Cylinder {
            half_height,
            radius,
            rounding: (0.25 * radius).max(ctx.min_thick),
        };
        let w = (0.5 * d.range(0.06, 0.14)).max(0.5 * ctx.min_thick);
        let rim = half_height * d.range(0.55, 0.85);
        let cup = Sdf::Difference {
            base: Box::new(solid.clone().shell(w)),
            cutters: vec![Sdf::half_space(-Vec3::Y, -rim)],
            k: 0.8 * w,
        };
        (solid, cup, 1, Some(Vec3::Y))
    } else {
        let solid = convex_body(d, ctx, 0.65);
        (solid.clone(), solid, d.int(1, 3), None)
    };
    let mut parts = vec![body];
    let mut dirs: Vec<Vec3> = Vec::new();
    for _ in 0..count {
        let mut u = Vec3::X;
        for _ in 0..12 {
            u = match up {
                Some(up) => d.perpendicular(up),
                None => d.direction(),
            };
            if dirs.iter().all(|v| v.dot(u) < 0.4) {
                break;
            }
        }
        dirs.push(u);
        let s = surface_point(&solid, u, 3.0);
        let n = solid.gradient(s, 1e-3).normalize_or(u);
        let axis = match up {
            // a mug's handle stands upright: the ring's plane contains the up axis
            Some(up) => n.cross(up).normalize_or(d.perpendicular(n)),
            None => d.perpendicular(n),
        };
        let major = d.range(0.28, 0.45);
        let minor = d.range(0.07, 0.13).max(0.6 * ctx.min_thick);
        let centre = s + n * major * d.range(-0.15, 0.25);
        let ring = Sdf::Torus {
            major,
            minor,
            cross_power: if d.chance(0.7) {
                2.0
            } else {
                d.range(2.5, 4.0)
            },
        }
        .transformed(Quat::from_rotation_arc(Vec3::Y, axis), centre, Vec3::ONE);
        // only the part outside the filled body: the handle, not its hidden half
        parts.push(ring.minus(vec![solid.clone()]));
    }
    let k = if d.chance(0.6) {
        d.range(0.02, 0.08)
    } else {
        0.0
    };
    Built {
        sdf: Sdf::SmoothUnion { children: parts, k }.rotated(d.rotation()),
        variant: if mug { "mug" } else { "solid" },
    }
}

// ---------------------------------------------------------------------------
// The mesher
// ---------------------------------------------------------------------------

/// Grid values closer to zero than this many cells are pushed to `+SNAP * h`.
const SNAP: f32 = 0.02;
/// Edge crossings are kept this far (fraction of the edge) from grid points.
const T_MIN: f32 = 1e-3;
/// A fan whose worst triangle is at least this good is used without a centre vertex.
const FAN_GOOD: f32 = 0.15;
/// Cells per evaluation block of the sparse sampler.
const BLOCK: usize = 4;

/// Mesh the zero set of `sdf` with `resolution` cells along the longest
/// side of its (tight) bounding box. Returns every component, in the SDF's
/// coordinates, with vertex normals from the SDF gradient (see
/// [`mesh_normals`]). Empty if the field has no inside.
pub fn mesh_sdf(sdf: &Sdf, resolution: u32) -> TriMesh {
    match GridFrame::new(sdf, resolution.clamp(MIN_RESOLUTION, MAX_RESOLUTION)) {
        Some(frame) => frame.mesh(sdf),
        None => TriMesh::default(),
    }
}

/// The sampling grid of one meshing.
struct GridFrame {
    origin: Vec3,
    /// Cell size.
    h: f32,
    /// Cells per axis.
    n: [usize; 3],
}

impl GridFrame {
    fn new(sdf: &Sdf, resolution: u32) -> Option<GridFrame> {
        let lip = sdf.lipschitz().max(1.0) * 1.1;
        let (lo, hi) = sdf.bounds();
        if !(lo.is_finite() && hi.is_finite()) || (hi - lo).min_element() <= 0.0 {
            return None;
        }
        // generous start box, then a tight one by octree search
        let pad = (hi - lo) * 0.1 + Vec3::splat(0.05);
        let (lo, hi) = (lo - pad, hi + pad);
        let min_size = (hi - lo).max_element() / (4.0 * resolution as f32);
        let (lo, hi) = tight_bounds(sdf, lo, hi, min_size, lip)?;
        let h = (hi - lo).max_element() / resolution as f32;
        if !(h > 0.0 && h.is_finite()) {
            return None;
        }
        const PAD: usize = 2;
        let cells = |e: f32| ((e / h).ceil() as usize).max(1) + 2 * PAD;
        let ext = hi - lo;
        let n = [cells(ext.x), cells(ext.y), cells(ext.z)];
        let centre = (lo + hi) * 0.5;
        let size = Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32) * h;
        Some(GridFrame {
            origin: centre - size * 0.5,
            h,
            n,
        })
    }

    fn mesh(&self, sdf: &Sdf) -> TriMesh {
        let values = self.sample(sdf);
        let (positions, indices) = march(&values, self.n, self.origin, self.h);
        let normals = mesh_normals(sdf, &positions, &indices, 0.25 * self.h);
        TriMesh {
            positions,
            normals,
            indices,
        }
    }

    /// Grid values: exact near the surface, the sign elsewhere (blocks whose
    /// centre value proves them empty of surface by the Lipschitz bound);
    /// snapped off zero; boundary forced outside.
    fn sample(&self, sdf: &Sdf) -> Vec<f32> {
        let lip = sdf.lipschitz().max(1.0) * 1.1;
        let [nx, ny, nz] = self.n;
        let (sx, sy) = (nx + 1, (nx + 1) * (ny + 1));
        let mut vals = vec![f32::NAN; sy * (nz + 1)];
        let point = |i: usize, j: usize, k: usize| {
            self.origin + Vec3::new(i as f32, j as f32, k as f32) * self.h
        };
        let nb = [nx.div_ceil(BLOCK), ny.div_ceil(BLOCK), nz.div_ceil(BLOCK)];
        let mut far = Vec::new();
        for bz in 0..nb[2] {
            for by in 0..nb[1] {
                for bx in 0..nb[0] {
                    let c0 = [bx * BLOCK, by * BLOCK, bz * BLOCK];
                    let c1 = [
                        (c0[0] + BLOCK).min(nx),
                        (c0[1] + BLOCK).min(ny),
                        (c0[2] + BLOCK).min(nz),
                    ];
                    let mid = |a: usize, b: usize| (a + b) as f32 * 0.5;
                    let centre = self.origin
                        + Vec3::new(mid(c0[0], c1[0]), mid(c0[1], c1[1]), mid(c0[2], c1[2]))
                            * self.h;
                    let half = Vec3::new(
                        (c1[0] - c0[0]) as f32,
                        (c1[1] - c0[1]) as f32,
                        (c1[2] - c0[2]) as f32,
                    ) * (0.5 * self.h);
                    let f = sdf.eval(centre);
                    if f.is_finite() && f.abs() > lip * half.length() {
                        far.push((c0, c1, f));
                        continue;
                    }
                    for k in c0[2]..=c1[2] {
                        for j in c0[1]..=c1[1] {
                            for i in c0[0]..=c1[0] {
                                let id = i + j * sx + k * sy;
                                if vals[id].is_nan() {
                                    let v = sdf.eval(point(i, j, k));
                                    vals[id] = if v.is_nan() { self.h } else { v };
                                }
                            }
                        }
                    }
                }
            }
        }
        for (c0, c1, f) in far {
            for k in c0[2]..=c1[2] {
                for j in c0[1]..=c1[1] {
                    for i in c0[0]..=c1[0] {
                        let id = i + j * sx + k * sy;
                        if vals[id].is_nan() {
                            vals[id] = f;
                        }
                    }
                }
            }
        }
        finish_grid(&mut vals, self.n, SNAP * self.h);
        vals
    }
}

/// Snap values off zero (to `+eps`) and force the grid boundary outside.
fn finish_grid(vals: &mut [f32], n: [usize; 3], eps: f32) {
    let [nx, ny, nz] = n;
    let mut id = 0;
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                let v = &mut vals[id];
                let border = i == 0 || j == 0 || k == 0 || i == nx || j == ny || k == nz;
                if !v.is_finite() {
                    *v = if *v < 0.0 && !border { -eps } else { eps };
                }
                if v.abs() < eps || (border && *v < eps) {
                    *v = eps;
                }
                id += 1;
            }
        }
    }
}

/// Smallest box around the inside of `sdf` within `[lo, hi]`, accurate to
/// about `min_size`: octree descent, discarding boxes that the Lipschitz
/// bound proves empty and boxes already inside the running result.
fn tight_bounds(sdf: &Sdf, lo: Vec3, hi: Vec3, min_size: f32, lip: f32) -> Option<(Vec3, Vec3)> {
    let mut acc: Option<(Vec3, Vec3)> = None;
    let mut stack = vec![(lo, hi)];
    while let Some((a, b)) = stack.pop() {
        if let Some((alo, ahi)) = acc {
            if a.cmpge(alo).all() && b.cmple(ahi).all() {
                continue;
            }
        }
        let c = (a + b) * 0.5;
        let r = ((b - a) * 0.5).length();
        let f = sdf.eval(c);
        if f > lip * r {
            continue;
        }
        if f < -lip * r || (b - a).max_element() <= min_size {
            acc = Some(match acc {
                Some((alo, ahi)) => (alo.min(a), ahi.max(b)),
                None => (a, b),
            });
            continue;
        }
        for o in 0..8 {
            let pick = |bit: usize, l: f32, m: f32, h: f32| {
                if o & bit == 0 {
                    (l, m)
                } else {
                    (m, h)
                }
            };
            let (x0, x1) = pick(1, a.x, c.x, b.x);
            let (y0, y1) = pick(2, a.y, c.y, b.y);
            let (z0, z1) = pick(4, a.z, c.z, b.z);
            stack.push((Vec3::new(x0, y0, z0), Vec3::new(x1, y1, z1)));
        }
    }
    acc
}

/// Cube connectivity: corner `c` is at `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`;
/// edge `4a + ub + 2uc` runs along axis `a` at offsets `(ub, uc)` on the two
/// other axes `b = a+1`, `c = a+2` (mod 3); face `2a + s` is the side `s` of
/// axis `a`, its corners listed counter-clockwise seen from outside the cube.
struct Cube {
    edge_corners: [[usize; 2]; 12],
    face_corners: [[usize; 4]; 6],
    /// `face_edges[f][i]` joins `face_corners[f][i]` and `face_corners[f][i+1]`.
    face_edges: [[usize; 4]; 6],
    /// Whether two edges lie on a common face.
    share_face: [[bool; 12]; 12],
}

fn cube() -> &'static Cube {
    static CUBE: OnceLock<Cube> = OnceLock::new();
    CUBE.get_or_init(|| {
        let mut edge_corners = [[0; 2]; 12];
        let mut edge_faces = [[0; 2]; 12];
        for a in 0..3 {
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for uc in 0..2 {
                for ub in 0..2 {
                    let e = 4 * a + ub + 2 * uc;
                    let lo = (ub << b) | (uc << c);
                    edge_corners[e] = [lo, lo | (1 << a)];
                    edge_faces[e] = [2 * b + ub, 2 * c + uc];
                }
            }
        }
        let edge_of = |p: usize, q: usize| -> usize {
            let diff = p ^ q;
            debug_assert!(diff.count_ones() == 1);
            let a = diff.trailing_zeros() as usize;
            let lo = p.min(q);
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            4 * a + ((lo >> b) & 1) + 2 * ((lo >> c) & 1)
        };
        let mut face_corners = [[0; 4]; 6];
        let mut face_edges = [[0; 4]; 6];
        for a in 0..3 {
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for s in 0..2 {
                // counter-clockwise seen from +a is (0,0),(1,0),(1,1),(0,1) in (b, c)
                let order: [(usize, usize); 4] = if s == 1 {
                    [(0, 0), (1, 0), (1, 1), (0, 1)]
                } else {
                    [(0, 0), (0, 1), (1, 1), (1, 0)]
                };
                let f = 2 * a + s;
                for (i, &(ub, uc)) in order.iter().enumerate() {
                    face_corners[f][i] = (s << a) | (ub << b) | (uc << c);
                }
                for i in 0..4 {
                    face_edges[f][i] = edge_of(face_corners[f][i], face_corners[f][(i + 1) % 4]);
                }
            }
        }
        let mut share_face = [[false; 12]; 12];
        for (e1, f1) in edge_faces.iter().enumerate() {
            for (e2, f2) in edge_faces.iter().enumerate() {
                share_face[e1][e2] = f1.iter().any(|f| f2.contains(f));
            }
        }
        Cube {
            edge_corners,
            face_corners,
            face_edges,
            share_face,
        }
    })
}

#[derive(Default)]
struct FastHasher(u64);

impl Hasher for FastHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x517c_c1b7_2722_0a95);
        }
    }

    fn write_u64(&mut self, x: u64) {
        let h = (self.0 ^ x).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        self.0 = h ^ (h >> 29);
    }
}

type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;

const NO_EDGE: u8 = u8::MAX;

/// Contour the grid `vals` (`(n+1)^3` points, x fastest) at zero. Inside is
/// `< 0`. Returns positions and counter-clockwise (seen from outside)
/// triangles. The grid boundary must be positive for the result to be closed.
fn march(vals: &[f32], n: [usize; 3], origin: Vec3, h: f32) -> (Vec<Vec3>, Vec<u32>) {
    let cube = cube();
    let [nx, ny, nz] = n;
    let (sx, sy) = (nx + 1, (nx + 1) * (ny + 1));
    assert_eq!(vals.len(), sy * (nz + 1));
    let offset: [usize; 8] =
        std::array::from_fn(|c| (c & 1) + ((c >> 1) & 1) * sx + ((c >> 2) & 1) * sy);
    let mut positions: Vec<Vec3> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    let mut edge_vertex: FastMap<u64, u32> = FastMap::default();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let base = i + j * sx + k * sy;
                let v: [f32; 8] = std::array::from_fn(|c| vals[base + offset[c]]);
                let mut mask = 0u32;
                for (c, &x) in v.iter().enumerate() {
                    if x < 0.0 {
                        mask |= 1 << c;
                    }
                }
                if mask == 0 || mask == 0xff {
                    continue;
                }
                let neg = |c: usize| mask & (1 << c) != 0;
                // segments on each face: next[e] = the edge after e in its loop
                let mut next = [NO_EDGE; 12];
                for f in 0..6 {
                    let fc = cube.face_corners[f];
                    let fe = cube.face_edges[f];
                    let s = [neg(fc[0]), neg(fc[1]), neg(fc[2]), neg(fc[3])];
                    let changes = (0..4).filter(|&q| s[q] != s[(q + 1) % 4]).count();
                    if changes == 2 {
                        let start = (0..4).find(|&q| s[q] && !s[(q + 3) % 4]).unwrap_or(0);
                        let end = (0..4).find(|&q| s[q] && !s[(q + 1) % 4]).unwrap_or(0);
                        next[fe[(start + 3) % 4]] = fe[end] as u8;
                    } else if changes == 4 {
                        // asymptotic decider: the saddle of the bilinear
                        // interpolant is positive iff the product of the
                        // positive diagonal exceeds that of the negative one
                        // (products commute, so both cells agree exactly)
                        let (p, q) = if s[0] { (1, 0) } else { (0, 1) };
                        let pos_prod = v[fc[p]] * v[fc[p + 2]];
                        let neg_prod = v[fc[q]] * v[fc[q + 2]];
                        for c in 0..4 {
                            if pos_prod > neg_prod {
                                // positive corners connected: cut off each negative corner
                                if s[c] {
                                    next[fe[(c + 3) % 4]] = fe[c] as u8;
                                }
                            } else if !s[c] {
                                // negative corners connected: cut off each positive corner
                                next[fe[c]] = fe[(c + 3) % 4] as u8;
                            }
                        }
                    }
                }
                // vertices on crossed edges (shared through the edge map)
                let mut vid = [u32::MAX; 12];
                for e in 0..12 {
                    if next[e] == NO_EDGE {
                        continue;
                    }
                    let [lo, hi] = cube.edge_corners[e];
                    let axis = (lo ^ hi).trailing_zeros() as usize;
                    let g = [i + (lo & 1), j + ((lo >> 1) & 1), k + ((lo >> 2) & 1)];
                    let key = ((g[0] + g[1] * sx + g[2] * sy) as u64) * 3 + axis as u64;
                    vid[e] = *edge_vertex.entry(key).or_insert_with(|| {
                        let (a, b) = (v[lo], v[hi]);
                        let t = (a / (a - b)).clamp(T_MIN, 1.0 - T_MIN);
                        let mut p = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32);
                        p[axis] += t;
                        positions.push(origin + p * h);
                        (positions.len() - 1) as u32
                    });
                }
                // chain into loops and triangulate
                let mut seen = 0u16;
                for e0 in 0..12 {
                    if next[e0] == NO_EDGE || seen & (1 << e0) != 0 {
                        continue;
                    }
                    let mut edges = [0usize; 12];
                    let mut len = 0;
                    let mut e = e0;
                    while len < 12 && seen & (1 << e) == 0 {
                        seen |= 1 << e;
                        edges[len] = e;
                        len += 1;
                        e = next[e] as usize;
                        if e == NO_EDGE as usize {
                            break;
                        }
                    }
                    debug_assert_eq!(e, e0, "open loop in cell ({i},{j},{k}) mask {mask:#x}");
                    triangulate(&edges[..len], &vid, cube, &mut positions, &mut indices);
                }
            }
        }
    }
    (positions, indices)
}

/// Signed shape quality of a triangle in (0, 1] (1 = equilateral; negative
/// when it faces away from `normal`).
fn quality(a: Vec3, b: Vec3, c: Vec3, normal: Vec3) -> f32 {
    let cr = (b - a).cross(c - a);
    let s = (b - a).length_squared() + (c - b).length_squared() + (a - c).length_squared();
    if s.is_nan() || s <= 0.0 {
        return -1.0;
    }
    let q = 2.0 * 3f32.sqrt() * cr.length() / s;
    if cr.dot(normal) > 0.0 {
        q
    } else {
        -q
    }
}

/// Triangulate one loop of a cell: the best fan whose diagonals join edges
/// on no common cube face, or a fan around a new centre vertex if that is
/// better (or no such fan exists).
fn triangulate(
    edges: &[usize],
    vid: &[u32; 12],
    cube: &Cube,
    positions: &mut Vec<Vec3>,
    indices: &mut Vec<u32>,
) {
    let n = edges.len();
    if n < 3 {
        debug_assert!(false, "loop of {n} edges");
        return;
    }
    let ids: Vec<u32> = edges.iter().map(|&e| vid[e]).collect();
    if n == 3 {
        indices.extend_from_slice(&[ids[0], ids[1], ids[2]]);
        return;
    }
    let p: Vec<Vec3> = ids.iter().map(|&v| positions[v as usize]).collect();
    let centre = p.iter().sum::<Vec3>() / n as f32;
    let mut normal = Vec3::ZERO;
    for i in 0..n {
        normal += (p[i] - centre).cross(p[(i + 1) % n] - centre);
    }
    let mut best: Option<(f32, usize)> = None;
    for apex in 0..n {
        let safe = (2..n - 1).all(|j| !cube.share_face[edges[apex]][edges[(apex + j) % n]]);
        if !safe {
            continue;
        }
        let q = (1..n - 1)
            .map(|j| quality(p[apex], p[(apex + j) % n], p[(apex + j + 1) % n], normal))
            .fold(f32::INFINITY, f32::min);
        if best.is_none_or(|(bq, _)| q > bq) {
            best = Some((q, apex));
        }
    }
    let qc = (0..n)
        .map(|i| quality(centre, p[i], p[(i + 1) % n], normal))
        .fold(f32::INFINITY, f32::min);
    match best {
        Some((q, apex)) if q >= FAN_GOOD || q >= qc => {
            for j in 1..n - 1 {
                indices.extend_from_slice(&[
                    ids[apex],
                    ids[(apex + j) % n],
                    ids[(apex + j + 1) % n],
                ]);
            }
        }
        _ => {
            positions.push(centre);
            let c = (positions.len() - 1) as u32;
            for i in 0..n {
                indices.extend_from_slice(&[c, ids[i], ids[(i + 1) % n]]);
            }
        }
    }
}

/// Vertex normals: the normalised SDF gradient (central differences with
/// step `eps`) where it is finite and within 60 degrees of the area-weighted
/// normal of the mesh; the area-weighted normal otherwise (creases, noise).
pub fn mesh_normals(sdf: &Sdf, positions: &[Vec3], indices: &[u32], eps: f32) -> Vec<Vec3> {
    let area = vertex_normals(positions, indices);
    positions
        .iter()
        .zip(area)
        .map(|(&p, a)| {
            let g = sdf.gradient(p, eps);
            let len = g.length();
            if len.is_finite() && len > 1e-12 {
                let n = g / len;
                if n.dot(a) >= 0.5 && n.is_finite() {
                    return n;
                }
            }
            a
        })
        .collect()
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[parent[x as usize] as usize];
        parent[x as usize] = p;
        x = p;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        parent[hi as usize] = lo;
    }
}

/// Keep only the connected component with the largest enclosed volume (drops
/// specks left by cuts and displacement, and inner void surfaces).
pub fn keep_largest_component(mesh: TriMesh) -> TriMesh {
    let nv = mesh.positions.len();
    let mut parent: Vec<u32> = (0..nv as u32).collect();
    for t in mesh.indices.chunks_exact(3) {
        union(&mut parent, t[0], t[1]);
        union(&mut parent, t[0], t[2]);
    }
    let mut volume = vec![0f64; nv];
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|i| mesh.positions[t[i] as usize].as_dvec3());
        let r = find(&mut parent, t[0]) as usize;
        volume[r] += a.dot(b.cross(c)) / 6.0;
    }
    let roots: Vec<usize> = (0..nv).filter(|&v| parent[v] as usize == v).collect();
    let used_roots: Vec<usize> = roots.into_iter().filter(|&r| volume[r] != 0.0).collect();
    if used_roots.len() <= 1 {
        return mesh;
    }
    let best =
        used_roots.iter().copied().fold(
            used_roots[0],
            |b, r| if volume[r] > volume[b] { r } else { b },
        );
    let mut remap = vec![u32::MAX; nv];
    let mut out = TriMesh::default();
    for (v, slot) in remap.iter_mut().enumerate() {
        if find(&mut parent, v as u32) as usize == best {
            *slot = out.positions.len() as u32;
            out.positions.push(mesh.positions[v]);
            if let Some(n) = mesh.normals.get(v) {
                out.normals.push(*n);
            }
        }
    }
    for t in mesh.indices.chunks_exact(3) {
        if remap[t[0] as usize] != u32::MAX {
            out.indices.extend(t.iter().map(|&i| remap[i as usize]));
        }
    }
    out
}

// ---------------------------------------------------------------------------
// Mesh checks
// ---------------------------------------------------------------------------

/// Triangles with a shape quality below this (see [`MeshReport::min_quality`]) count as degenerate.
pub const DEGENERATE_QUALITY: f32 = 1e-4;

/// Topology and geometry facts about a triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshReport {
    pub vertices: usize,
    pub edges: usize,
    pub triangles: usize,
    /// Indices out of range.
    pub invalid_indices: usize,
    /// Edges in exactly one triangle.
    pub boundary_edges: usize,
    /// Edges in more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges in two triangles that traverse it in the same direction.
    pub misoriented_edges: usize,
    /// Vertices whose triangles do not form a single fan.
    pub non_manifold_vertices: usize,
    /// Triangles with a repeated index or quality below [`DEGENERATE_QUALITY`].
    pub degenerate_triangles: usize,
    /// Triangles with the same vertex set as another.
    pub duplicate_triangles: usize,
    /// Vertices used by no triangle.
    pub unused_vertices: usize,
    /// Non-finite positions or normals.
    pub non_finite: usize,
    /// Normals missing or not of unit length.
    pub bad_normals: usize,
    /// Connected components (over used vertices).
    pub components: usize,
    /// V - E + F over used vertices.
    pub euler: i64,
    pub signed_volume: f64,
    pub area: f64,
    /// Worst triangle shape quality, `4 sqrt(3) area / sum of squared edge lengths` (1 = equilateral).
    pub min_quality: f32,
}

impl MeshReport {
    /// Closed, oriented, manifold, non-degenerate, finite, with unit normals
    /// and a positive volume.
    pub fn is_clean(&self) -> bool {
        self.triangles > 0
            && self.invalid_indices == 0
            && self.boundary_edges == 0
            && self.non_manifold_edges == 0
            && self.misoriented_edges == 0
            && self.non_manifold_vertices == 0
            && self.degenerate_triangles == 0
            && self.duplicate_triangles == 0
            && self.unused_vertices == 0
            && self.non_finite == 0
            && self.bad_normals == 0
            && self.signed_volume > 0.0
    }

    /// Total genus of a closed orientable mesh: `components - euler / 2`.
    pub fn genus(&self) -> i64 {
        self.components as i64 - self.euler / 2
    }
}

/// Check a mesh (see [`MeshReport`]).
pub fn analyse(mesh: &TriMesh) -> MeshReport {
    let nv = mesh.positions.len();
    let mut r = MeshReport {
        vertices: nv,
        triangles: mesh.indices.len() / 3,
        min_quality: f32::INFINITY,
        ..MeshReport::default()
    };
    r.non_finite = mesh.positions.iter().filter(|p| !p.is_finite()).count()
        + mesh.normals.iter().filter(|n| !n.is_finite()).count();
    r.bad_normals = if mesh.normals.len() != nv {
        nv.max(1)
    } else {
        mesh.normals
            .iter()
            .filter(|n| (n.length() - 1.0).abs() > 1e-3)
            .count()
    };
    let mut directed: FastMap<u64, u32> = FastMap::default();
    let mut tris = Vec::with_capacity(r.triangles);
    let mut used = vec![false; nv];
    for t in mesh.indices.chunks_exact(3) {
        if t.iter().any(|&i| i as usize >= nv) {
            r.invalid_indices += 1;
            continue;
        }
        let [a, b, c] = [t[0], t[1], t[2]];
        for &i in t {
            used[i as usize] = true;
        }
        let [pa, pb, pc] = [a, b, c].map(|i| mesh.positions[i as usize]);
        let q = quality(pa, pb, pc, (pb - pa).cross(pc - pa));
        r.min_quality = r.min_quality.min(q.max(0.0));
        if a == b || b == c || a == c || q < DEGENERATE_QUALITY {
            r.degenerate_triangles += 1;
        }
        let cr = (pb - pa).as_dvec3().cross((pc - pa).as_dvec3());
        r.area += 0.5 * cr.length();
        r.signed_volume += pa.as_dvec3().dot(pb.as_dvec3().cross(pc.as_dvec3())) / 6.0;
        for (x, y) in [(a, b), (b, c), (c, a)] {
            *directed.entry(((x as u64) << 32) | y as u64).or_insert(0) += 1;
        }
        tris.push([a, b, c]);
    }
    if r.min_quality == f32::INFINITY {
        r.min_quality = 0.0;
    }
    let mut undirected: FastMap<u64, (u32, u32)> = FastMap::default();
    for (&key, &count) in &directed {
        let (x, y) = ((key >> 32) as u32, key as u32);
        let (lo, hi) = (x.min(y), x.max(y));
        let e = undirected
            .entry(((lo as u64) << 32) | hi as u64)
            .or_insert((0, 0));
        if x == lo {
            e.0 += count;
        } else {
            e.1 += count;
        }
    }
    r.edges = undirected.len();
    for &(fwd, back) in undirected.values() {
        match fwd + back {
            1 => r.boundary_edges += 1,
            2 => {
                if fwd != 1 {
                    r.misoriented_edges += 1;
                }
            }
            _ => r.non_manifold_edges += 1,
        }
    }
    let mut sorted: Vec<[u32; 3]> = tris
        .iter()
        .map(|t| {
            let mut s = *t;
            s.sort_unstable();
            s
        })
        .collect();
    sorted.sort_unstable();
    r.duplicate_triangles = sorted.windows(2).filter(|w| w[0] == w[1]).count();
    // vertex fans: the opposite edges (b -> c) of the triangles at v form one cycle
    let mut start = vec![0usize; nv + 1];
    for t in &tris {
        for &v in t {
            start[v as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut opposite = vec![(0u32, 0u32); start[nv]];
    for t in &tris {
        for i in 0..3 {
            let v = t[i] as usize;
            opposite[fill[v]] = (t[(i + 1) % 3], t[(i + 2) % 3]);
            fill[v] += 1;
        }
    }
    for v in 0..nv {
        let fan = &opposite[start[v]..start[v + 1]];
        if fan.is_empty() {
            continue;
        }
        let mut steps = 0;
        let mut cur = fan[0].1;
        while steps <= fan.len() {
            steps += 1;
            if cur == fan[0].0 {
                break;
            }
            match fan.iter().find(|(b, _)| *b == cur) {
                Some(&(_, c)) => cur = c,
                None => {
                    steps = usize::MAX;
                    break;
                }
            }
        }
        if steps != fan.len() {
            r.non_manifold_vertices += 1;
        }
    }
    r.unused_vertices = used.iter().filter(|u| !**u).count();
    let mut parent: Vec<u32> = (0..nv as u32).collect();
    for t in &tris {
        union(&mut parent, t[0], t[1]);
        union(&mut parent, t[0], t[2]);
    }
    r.components = (0..nv)
        .filter(|&v| used[v] && parent[v] as usize == v)
        .count();
    let used_count = used.iter().filter(|u| **u).count();
    r.euler = used_count as i64 - r.edges as i64 + tris.len() as i64;
    r
}

// ---------------------------------------------------------------------------
// Unit tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_tables_are_consistent() {
        let cube = cube();
        for f in 0..6 {
            let a = f / 2;
            let s = f % 2;
            let c = cube.face_corners[f]
                .map(|c| Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32));
            // all on the face, counter-clockwise seen from outside
            for p in c {
                assert_eq!(p[a], s as f32);
            }
            let normal = (c[1] - c[0]).cross(c[2] - c[1]);
            let mut outward = Vec3::ZERO;
            outward[a] = if s == 1 { 1.0 } else { -1.0 };
            assert!(normal.dot(outward) > 0.0, "face {f}");
            for i in 0..4 {
                let [p, q] = cube.edge_corners[cube.face_edges[f][i]];
                let pair = [cube.face_corners[f][i], cube.face_corners[f][(i + 1) % 4]];
                assert!(pair.contains(&p) && pair.contains(&q));
            }
        }
        // every edge is on exactly two faces; opposite edges share none
        for e in 0..12 {
            let faces = (0..6).filter(|&f| cube.face_edges[f].contains(&e)).count();
            assert_eq!(faces, 2);
            assert_eq!((0..12).filter(|&o| cube.share_face[e][o]).count(), 7);
        }
    }

    /// Every one of the 256 corner sign patterns, with several value sets
    /// (both face-decider outcomes), meshed alone in a padded grid: closed,
    /// oriented, manifold.
    #[test]
    fn all_cell_configurations_close() {
        let mut rng = Pcg32::new(7, 3);
        for mask in 1..255u32 {
            for trial in 0..6 {
                // 3x3x3 cells; the middle cell's corners carry the pattern
                let n = [3, 3, 3];
                let mut vals = vec![1.0f32; 64];
                for c in 0..8 {
                    let (x, y, z) = (1 + (c & 1), 1 + ((c >> 1) & 1), 1 + ((c >> 2) & 1));
                    let mag = if trial == 0 {
                        1.0
                    } else {
                        0.05 + rng.next_f32()
                    };
                    vals[x + 4 * y + 16 * z] = if mask & (1 << c) != 0 { -mag } else { mag };
                }
                finish_grid(&mut vals, n, 1e-3);
                let (positions, indices) = march(&vals, n, Vec3::ZERO, 1.0);
                let normals = vertex_normals(&positions, &indices);
                let r = analyse(&TriMesh {
                    positions,
                    normals,
                    indices,
                });
                assert!(r.is_clean(), "mask {mask:#x} trial {trial}: {r:?}");
            }
        }
    }

    /// A grid of independent random values: every ambiguous face and cell
    /// occurs many times. The result must still be a closed oriented manifold.
    #[test]
    fn random_fields_give_closed_manifolds() {
        let mut rng = Pcg32::new(11, 5);
        for round in 0..16 {
            let n = [14, 11, 13];
            let count = 15 * 12 * 14;
            let bias = [0.0, 0.3, -0.3, 0.1][round % 4];
            let mut vals: Vec<f32> = (0..count)
                .map(|_| 2.0 * rng.next_f32() - 1.0 + bias)
                .collect();
            finish_grid(&mut vals, n, 0.02);
            let (positions, indices) = march(&vals, n, Vec3::splat(-1.0), 0.1);
            let normals = vertex_normals(&positions, &indices);
            let r = analyse(&TriMesh {
                positions,
                normals,
                indices,
            });
            assert_eq!(r.boundary_edges, 0, "{r:?}");
            assert_eq!(r.non_manifold_edges, 0, "{r:?}");
            assert_eq!(r.misoriented_edges, 0, "{r:?}");
            assert_eq!(r.non_manifold_vertices, 0, "{r:?}");
            assert_eq!(r.duplicate_triangles, 0, "{r:?}");
            assert_eq!(r.degenerate_triangles, 0, "{r:?}");
            assert_eq!(r.euler % 2, 0, "{r:?}");
            assert!(r.triangles > 1000, "{r:?}");
        }
    }

    fn random_point(rng: &mut Pcg32, extent: f32) -> Vec3 {
        Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 * extent
            - Vec3::splat(extent)
    }

    fn bounds_contain_inside(sdf: &Sdf, rng: &mut Pcg32) {
        let (lo, hi) = sdf.bounds();
        for _ in 0..20_000 {
            let p = random_point(rng, 2.0);
            if sdf.eval(p) < 0.0 {
                assert!(p.cmpge(lo).all() && p.cmple(hi).all(), "{sdf:?} at {p}");
            }
        }
    }

    /// The Lipschitz bounds hold (finite differences at random points), the
    /// bounds contain the inside, and the exact primitives are exact where
    /// it is easy to check.
    #[test]
    fn sdf_primitives_and_lipschitz_bounds() {
        let cases = vec![
            Sdf::Sphere { radius: 0.7 },
            Sdf::Box {
                half: Vec3::new(0.3, 0.6, 0.9),
            },
            Sdf::RoundBox {
                half: Vec3::new(0.3, 0.6, 0.9),
                radius: 0.2,
            },
            Sdf::Capsule {
                half_length: 0.5,
                radius: 0.3,
            },
            Sdf::Cylinder {
                half_height: 0.5,
                radius: 0.4,
                rounding: 0.1,
            },
            Sdf::RoundCone {
                bottom_radius: 0.5,
                top_radius: 0.2,
                height: 0.9,
            },
            Sdf::torus(0.7, 0.2),
            Sdf::Torus {
                major: 0.7,
                minor: 0.2,
                cross_power: 5.0,
            },
            Sdf::Box {
                half: Vec3::new(0.3, 0.6, 0.9),
            }
            .transformed(
                Quat::from_rotation_y(0.7),
                Vec3::X,
                Vec3::new(0.5, 1.3, 1.0),
            ),
            Sdf::SmoothUnion {
                children: vec![Sdf::Sphere { radius: 0.5 }, Sdf::torus(0.7, 0.2)],
                k: 0.3,
            },
            Sdf::Sphere { radius: 0.8 }
                .shell(0.05)
                .minus(vec![Sdf::half_space(Vec3::Y, 0.2)]),
            Sdf::Displace {
                inner: Box::new(Sdf::Sphere { radius: 0.8 }),
                noise: Noise {
                    seed: 3,
                    frequency: 2.0,
                    octaves: 3,
                    gain: 0.5,
                },
                amplitude: 0.1,
            },
        ];
        let mut rng = Pcg32::new(1, 2);
        for sdf in &cases {
            let lip = sdf.lipschitz();
            let mut worst = 0.0f32;
            for _ in 0..20_000 {
                let a = random_point(&mut rng, 2.0);
                let b = a + random_point(&mut rng, 1.0) * 0.01;
                let slope = (sdf.eval(a) - sdf.eval(b)).abs() / (a - b).length();
                worst = worst.max(slope);
            }
            assert!(worst <= lip * 1.02, "{sdf:?}: slope {worst} > {lip}");
            bounds_contain_inside(sdf, &mut rng);
        }
        // exact values
        let b = Sdf::Box {
            half: Vec3::new(0.3, 0.6, 0.9),
        };
        assert!((b.eval(Vec3::new(1.3, 0.0, 0.0)) - 1.0).abs() < 1e-6);
        assert!((b.eval(Vec3::ZERO) + 0.3).abs() < 1e-6);
        let t = Sdf::torus(0.7, 0.2);
        assert!((t.eval(Vec3::new(0.7, 0.5, 0.0)) - 0.3).abs() < 1e-6);
        let e = Sdf::superquadric(Vec3::splat(0.5), 1.0, 1.0);
        assert!((e.eval(Vec3::new(0.0, 1.5, 0.0)) - 1.0).abs() < 1e-5);
        assert!((e.eval(Vec3::new(0.3, 0.3, 0.0)) - (0.18f32.sqrt() - 0.5)).abs() < 1e-5);
    }

    /// Superquadrics: the gradient is right, the field never exceeds the
    /// distance outside and `bound * distance` inside.
    #[test]
    fn superquadric_field_is_conservative() {
        let mut rng = Pcg32::new(5, 6);
        for (radii, e1, e2) in [
            (Vec3::new(1.0, 0.4, 0.6), 0.2, 0.2),
            (Vec3::new(1.0, 0.35, 0.5), 1.0, 1.0),
            (Vec3::new(1.0, 0.35, 0.5), 2.0, 2.0),
            (Vec3::new(0.4, 1.0, 0.8), 0.3, 1.9),
            (Vec3::new(0.5, 0.35, 1.0), 1.8, 0.25),
        ] {
            let s = Superquadric::new(radii, e1, e2);
            let sdf = Sdf::Superquadric(s.clone());
            assert!(s.bound() >= 1.0 && s.bound() < 8.0, "{s:?}");
            // dense surface samples: u / g(u)
            let surface: Vec<Vec3> = (0..40_000)
                .map(|_| {
                    let u = random_point(&mut rng, 1.0).normalize_or(Vec3::X);
                    u / s.gauge(u).0
                })
                .collect();
            for _ in 0..400 {
                let p = random_point(&mut rng, 1.6);
                let dist = surface
                    .iter()
                    .map(|x| (*x - p).length())
                    .fold(f32::INFINITY, f32::min);
                let f = sdf.eval(p);
                if f > 0.0 {
                    assert!(f <= dist * 1.01 + 0.03, "{s:?} at {p}: {f} > {dist}");
                } else {
                    assert!(-f <= s.bound() * dist + 0.03, "{s:?} at {p}: {f} vs {dist}");
                }
            }
            bounds_contain_inside(&sdf, &mut rng);
            for _ in 0..1000 {
                let p = random_point(&mut rng, 1.5);
                let eps = 1e-3;
                if p.abs().min_element() < 2.0 * eps {
                    continue; // kinks on the coordinate planes (e = 2)
                }
                let (_, g) = s.gauge(p);
                let fd = Vec3::new(
                    s.gauge(p + Vec3::X * eps).0 - s.gauge(p - Vec3::X * eps).0,
                    s.gauge(p + Vec3::Y * eps).0 - s.gauge(p - Vec3::Y * eps).0,
                    s.gauge(p + Vec3::Z * eps).0 - s.gauge(p - Vec3::Z * eps).0,
                ) / (2.0 * eps);
                assert!(
                    (fd - g).length() < 0.03 * g.length().max(1.0),
                    "{s:?} {p}: {fd} vs {g}"
                );
            }
        }
    }

    #[test]
    fn noise_is_bounded_and_smooth() {
        let noise = Noise {
            seed: 9,
            frequency: 1.7,
            octaves: 3,
            gain: 0.5,
        };
        let mut rng = Pcg32::new(4, 4);
        for _ in 0..10_000 {
            let p = random_point(&mut rng, 5.0);
            let v = noise.eval(p);
            assert!((-1.0..=1.0).contains(&v));
            assert_eq!(v, noise.eval(p));
        }
    }

    #[test]
    fn kind_mix_holds_per_block() {
        for seed in [0u64, 1, 99] {
            for block in 0..5u64 {
                let mut counts = HashMap::new();
                for i in 0..KIND_BLOCK {
                    *counts
                        .entry(kind_for(block * KIND_BLOCK + i, seed))
                        .or_insert(0u32) += 1;
                }
                for (kind, n) in KIND_MIX {
                    assert_eq!(counts.get(&kind).copied().unwrap_or(0), n);
                }
            }
        }
        // the order differs between blocks and seeds
        let order = |seed, block| -> Vec<ShapeKind> {
            (0..KIND_BLOCK)
                .map(|i| kind_for(block * KIND_BLOCK + i, seed))
                .collect()
        };
        assert_ne!(order(0, 0), order(0, 1));
        assert_ne!(order(0, 0), order(1, 0));
    }

    #[test]
    fn analyse_finds_defects() {
        // a tetrahedron, outward
        let tet = TriMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            normals: vec![Vec3::Y; 4],
            indices: vec![0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3],
        };
        let r = analyse(&tet);
        assert!(r.is_clean(), "{r:?}");
        assert_eq!((r.euler, r.components, r.genus()), (2, 1, 0));
        assert!((r.signed_volume - 1.0 / 6.0).abs() < 1e-9);
        // one face flipped
        let mut flipped = tet.clone();
        flipped.indices.swap(0, 1);
        assert_eq!(analyse(&flipped).misoriented_edges, 3);
        // one face missing
        let mut open = tet.clone();
        open.indices.truncate(9);
        assert_eq!(analyse(&open).boundary_edges, 3);
        // a duplicated face makes edges non-manifold
        let mut dup = tet.clone();
        dup.indices.extend_from_slice(&[0, 2, 1]);
        let r = analyse(&dup);
        assert!(r.duplicate_triangles == 1 && r.non_manifold_edges == 3);
        // two tetrahedra sharing only a vertex: a non-manifold vertex
        let mut bow = tet.clone();
        bow.positions.extend([-Vec3::X, -Vec3::Y, -Vec3::Z]);
        bow.normals.extend([Vec3::Y; 3]);
        bow.indices
            .extend_from_slice(&[0, 4, 5, 0, 6, 4, 0, 5, 6, 4, 6, 5]);
        let r = analyse(&bow);
        assert_eq!(r.non_manifold_vertices, 1, "{r:?}");
        // a degenerate triangle
        let mut deg = tet;
        deg.positions[3] = Vec3::new(0.5, 0.5, 0.0);
        assert!(analyse(&deg).degenerate_triangles > 0);
    }

    #[test]
    fn largest_component_is_kept() {
        let two = Sdf::Union(vec![
            Sdf::Sphere { radius: 0.6 },
            Sdf::Sphere { radius: 0.3 }.translated(Vec3::X * 1.5),
        ]);
        let mesh = mesh_sdf(&two, 24);
        assert_eq!(analyse(&mesh).components, 2);
        let one = keep_largest_component(mesh);
        let r = analyse(&one);
        assert!(r.is_clean() && r.components == 1, "{r:?}");
        assert!(one.positions.iter().all(|p| p.x < 0.7));
    }
}
