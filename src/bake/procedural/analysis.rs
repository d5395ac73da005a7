//! Mesh checks: topology and geometry facts about a triangle mesh ([`MeshReport`]).

use crate::scene::TriMesh;

use super::march::{quality, FastMap};
use super::repair::union;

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
