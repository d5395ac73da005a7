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

use std::fmt;
use std::path::{Path, PathBuf};

use crate::scene::animation::normalisation;
use crate::scene::TriMesh;
use crate::util::rng::Pcg32;

mod analysis;
mod draw;
mod march;
mod noise;
mod repair;
mod sdf;
mod shapes;
#[cfg(test)]
mod tests;

pub use analysis::{analyse, MeshReport, DEGENERATE_QUALITY};
pub use march::mesh_sdf;
pub use noise::Noise;
pub use repair::{keep_largest_component, mesh_normals};
pub use sdf::{smax, smin, Sdf, Superquadric, Transformed};

use draw::{mix64, Draw};
use march::GridFrame;
use shapes::{build, Built, Ctx};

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
