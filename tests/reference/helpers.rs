//! The fixtures of tests/reference.rs: meshes, scenes, lights and small statistics.

use super::*;

// ------------------------------------------------------------- helpers

/// A rectangle centred at `c` spanned by `±a`, `±b` (two triangles, normal a x b).
pub(super) fn quad(c: Vec3, a: Vec3, b: Vec3) -> TriMesh {
    let n = a.cross(b).normalize();
    TriMesh {
        positions: vec![c - a - b, c + a - b, c + a + b, c - a + b],
        normals: vec![n; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
    }
}

/// An icosphere (closed, shared vertices, outward counter-clockwise faces).
pub(super) fn icosphere(subdiv: u32, radius: f32, centre: Vec3) -> TriMesh {
    let t = (1.0 + 5.0f32.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vec3::from_array(*p).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = deeplight::reference::bench::ICOSAHEDRON_FACES.to_vec();
    for _ in 0..subdiv {
        let mut mid = HashMap::new();
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                v.len() as u32 - 1
            })
        };
        let mut nf = Vec::new();
        for [a, b, c] in f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            nf.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    TriMesh {
        positions: v.iter().map(|p| centre + *p * radius).collect(),
        normals: v.clone(),
        indices: f.into_iter().flatten().collect(),
    }
}

/// The same triangles with unshared vertices and face normals (flat shading).
pub(super) fn flat(m: &TriMesh) -> TriMesh {
    let mut f = TriMesh::default();
    for t in m.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| m.positions[t[k] as usize]);
        let n = (b - a).cross(c - a).normalize();
        let base = f.positions.len() as u32;
        f.positions.extend([a, b, c]);
        f.normals.extend([n; 3]);
        f.indices.extend([base, base + 1, base + 2]);
    }
    f
}

pub(super) fn diffuse(albedo: f32) -> Material {
    Material {
        albedo: Vec3::splat(albedo),
        medium: None,
    }
}

pub(super) fn ground(albedo: f32) -> Ground {
    Ground {
        size: 1.0,
        albedo: Vec3::splat(albedo),
    }
}

pub(super) fn scene(
    object: TriMesh,
    gnd: TriMesh,
    material: Material,
    g: f32,
    light: TraceLight,
) -> TraceScene {
    TraceScene::new(
        &FrameGeometry {
            object,
            ground: gnd,
        },
        &material,
        &ground(g),
        light,
    )
    .expect("valid trace scene")
}

pub(super) fn env_light(map: EnvMap, scale: f32, rotation_deg: f32) -> TraceLight {
    TraceLight::from_light(&Light::EnvMap {
        map: Arc::new(map),
        path: "test.exr".into(),
        scale,
        rotation_deg,
    })
}

pub(super) fn big_floor() -> TriMesh {
    quad(Vec3::ZERO, Vec3::Z * 500.0, Vec3::X * 500.0) // normal +Y
}

pub(super) fn up(p: Vec3) -> SurfacePoint {
    SurfacePoint {
        position: p,
        normal: Vec3::Y,
        on_object: false,
    }
}

/// Occluded fraction of the cosine-weighted hemisphere of a point on a
/// floor at distance `h` from a perpendicular wall, rays of length `r`:
/// occluded iff -w_x >= h/r, and (w_x, w_z) is uniform on the unit disk,
/// so AO = 1 - (acos(s) - s sqrt(1 - s^2)) / pi with s = h / r (s < 1).
pub(super) fn corner_ao(h: f32, r: f32) -> f32 {
    let s = (h / r).min(1.0);
    1.0 - (s.acos() - s * (1.0 - s * s).sqrt()) / PI
}

pub(super) fn corner_scene() -> TraceScene {
    // Floor y = 0 (ground) and wall x = 0 (object), both 200 units wide.
    let wall = quad(Vec3::new(0.0, 100.0, 0.0), Vec3::Y * 100.0, Vec3::Z * 100.0);
    scene(wall, big_floor(), diffuse(0.5), 0.5, TraceLight::None)
}

pub(super) fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
}

pub(super) fn std(v: &[f32]) -> f64 {
    let m = mean(v);
    (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)).sqrt()
}

pub(super) fn lum(v: Vec3) -> f32 {
    (v.x + v.y + v.z) / 3.0
}
