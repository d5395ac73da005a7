//! After meshing: SDF-gradient vertex normals and keeping the largest component.

use glam::Vec3;

use crate::scene::animation::vertex_normals;
use crate::scene::TriMesh;

use super::sdf::Sdf;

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

pub(super) fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[parent[x as usize] as usize];
        parent[x as usize] = p;
        x = p;
    }
    x
}

pub(super) fn union(parent: &mut [u32], a: u32, b: u32) {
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
