//! The mesher: grid sampling and the manifold-by-construction marching cubes.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::OnceLock;

use glam::Vec3;

use crate::scene::TriMesh;

use super::repair::mesh_normals;
use super::sdf::Sdf;
use super::{MAX_RESOLUTION, MIN_RESOLUTION};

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
pub(super) struct GridFrame {
    origin: Vec3,
    /// Cell size.
    pub(super) h: f32,
    /// Cells per axis.
    n: [usize; 3],
}

impl GridFrame {
    pub(super) fn new(sdf: &Sdf, resolution: u32) -> Option<GridFrame> {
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

    pub(super) fn mesh(&self, sdf: &Sdf) -> TriMesh {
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
pub(super) fn finish_grid(vals: &mut [f32], n: [usize; 3], eps: f32) {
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
pub(super) struct Cube {
    pub(super) edge_corners: [[usize; 2]; 12],
    pub(super) face_corners: [[usize; 4]; 6],
    /// `face_edges[f][i]` joins `face_corners[f][i]` and `face_corners[f][i+1]`.
    pub(super) face_edges: [[usize; 4]; 6],
    /// Whether two edges lie on a common face.
    pub(super) share_face: [[bool; 12]; 12],
}

pub(super) fn cube() -> &'static Cube {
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
pub(super) struct FastHasher(u64);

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

pub(super) type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;

const NO_EDGE: u8 = u8::MAX;

/// Contour the grid `vals` (`(n+1)^3` points, x fastest) at zero. Inside is
/// `< 0`. Returns positions and counter-clockwise (seen from outside)
/// triangles. The grid boundary must be positive for the result to be closed.
pub(super) fn march(vals: &[f32], n: [usize; 3], origin: Vec3, h: f32) -> (Vec<Vec3>, Vec<u32>) {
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
pub(super) fn quality(a: Vec3, b: Vec3, c: Vec3, normal: Vec3) -> f32 {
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
