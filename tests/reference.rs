//! The CPU path tracer against analytic answers: AO on a plane and in an
//! inner corner, its 1/sqrt(spp) convergence, irradiance from a constant
//! environment and from a point light, the furnace, SSS energy
//! conservation and monotonicity, holes, extremes, determinism and bad input.
//! Sample counts are small; long convergence runs are in `deeplight bench trace`.

use std::collections::HashMap;
use std::f32::consts::PI;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use deeplight::reference::{
    render_image, Effect, ReferenceError, RenderSettings, SamplerKind, SurfacePoint, TraceLight,
    TraceParams, TraceScene,
};
use deeplight::scene::{Camera, EnvMap, FrameGeometry, Ground, Light, Material, Medium, TriMesh};
use glam::Vec3;

#[path = "reference/helpers.rs"]
mod helpers;
use helpers::*;

// ------------------------------------------------------------------ AO

#[test]
fn ao_on_a_large_plane_is_one() {
    let s = scene(
        TriMesh::default(),
        big_floor(),
        diffuse(0.5),
        0.5,
        TraceLight::None,
    );
    let pts: Vec<SurfacePoint> = (0..64)
        .map(|i| {
            up(Vec3::new(
                i as f32 * 0.37 - 10.0,
                0.0,
                i as f32 * 0.11 - 3.0,
            ))
        })
        .collect();
    for sampler in [SamplerKind::Random, SamplerKind::Sobol] {
        let ao = s
            .ao(&pts, 0.1, &TraceParams::new(64, 3).with_sampler(sampler))
            .unwrap();
        assert!(ao.iter().all(|&a| a == 1.0), "{ao:?}");
    }
    // Two-sided: the underside is unoccluded too.
    let below = [SurfacePoint {
        position: Vec3::ZERO,
        normal: -Vec3::Y,
        on_object: false,
    }];
    assert_eq!(
        s.ao(&below, 0.1, &TraceParams::new(64, 3)).unwrap(),
        vec![1.0]
    );
}

#[test]
fn ao_in_an_inner_corner_matches_the_analytic_value() {
    let s = corner_scene();
    let r = 0.1;
    for hr in [0.05f32, 0.3, 0.6, 0.9, 1.5] {
        let h = hr * r;
        let pts: Vec<SurfacePoint> = (0..64)
            .map(|i| up(Vec3::new(h, 0.0, i as f32 * 0.05 - 1.6)))
            .collect();
        let ao = s.ao(&pts, r, &TraceParams::new(1024, 11)).unwrap();
        let (got, want) = (mean(&ao), corner_ao(h, r) as f64);
        // Binomial standard error with plain random sampling over 65536 rays: <= 0.002.
        assert!(
            (got - want).abs() < 0.006,
            "h/r = {hr}: AO {got} vs analytic {want}"
        );
    }
    // A larger radius, and the radius honoured exactly: at h = r nothing is occluded.
    let pts = [up(Vec3::new(0.2, 0.0, 0.0))];
    let ao = s.ao(&pts, 0.2, &TraceParams::new(256, 1)).unwrap()[0];
    assert!(ao > 0.999, "{ao}");
    let ao = s.ao(&pts, 0.4, &TraceParams::new(8192, 1)).unwrap()[0];
    assert!(
        (ao - corner_ao(0.2, 0.4)).abs() < 0.01,
        "{ao} vs {}",
        corner_ao(0.2, 0.4)
    );
}

#[test]
fn ao_converges_at_the_inverse_sqrt_rate() {
    // 400 independent estimates (one per point index = one per seed) at
    // spp 16 and 256: with random sampling the standard deviation falls by
    // sqrt(256 / 16) = 4; Owen-scrambled Sobol falls at least as fast.
    let s = corner_scene();
    let (r, h) = (0.1, 0.04);
    let pts: Vec<SurfacePoint> = (0..400).map(|_| up(Vec3::new(h, 0.0, 0.0))).collect();
    let want = corner_ao(h, r) as f64;
    for (sampler, lo, hi) in [
        (SamplerKind::Random, 3.3, 4.8),
        (SamplerKind::Sobol, 3.6, 100.0),
    ] {
        let a16 = s
            .ao(&pts, r, &TraceParams::new(16, 5).with_sampler(sampler))
            .unwrap();
        let a256 = s
            .ao(&pts, r, &TraceParams::new(256, 5).with_sampler(sampler))
            .unwrap();
        let ratio = std(&a16) / std(&a256);
        assert!(
            (lo..=hi).contains(&ratio),
            "{sampler:?}: std {} at 16 spp, {} at 256 spp, ratio {ratio}",
            std(&a16),
            std(&a256)
        );
        // And both are unbiased.
        assert!((mean(&a16) - want).abs() < 4.0 * std(&a16) / 20.0 + 1e-3);
        assert!((mean(&a256) - want).abs() < 4.0 * std(&a256) / 20.0 + 1e-3);
    }
}

// ---------------------------------------------------------- irradiance

#[test]
fn constant_environment_gives_pi_l_on_an_up_facing_point() {
    let l = Vec3::new(0.5, 1.0, 2.0);
    let s = scene(
        TriMesh::default(),
        big_floor(),
        diffuse(0.5),
        0.5,
        env_light(EnvMap::constant(64, 32, l), 1.0, 30.0),
    );
    let pts: Vec<SurfacePoint> = (0..64)
        .map(|i| up(Vec3::new(i as f32 * 0.1, 0.0, 0.0)))
        .collect();
    for sampler in [SamplerKind::Random, SamplerKind::Sobol] {
        let e = s
            .direct(&pts, &TraceParams::new(256, 2).with_sampler(sampler))
            .unwrap();
        let m: Vec3 = e.iter().copied().sum::<Vec3>() / e.len() as f32;
        let rel = (m / (PI * l) - Vec3::ONE).abs().max_element();
        assert!(rel < 0.01, "{sampler:?}: E = {m}, pi L = {}", PI * l);
    }
    // Nothing to reflect the light: E_indirect = 0 exactly.
    let gi = s.indirect(&pts[..8], &TraceParams::new(16, 2)).unwrap();
    assert!(gi.iter().all(|&g| g == Vec3::ZERO));
}

#[test]
fn environment_importance_sampling_matches_quadrature() {
    // A non-constant, rotated, scaled map (a hot spot + a gradient) and
    // tilted normals, no geometry: E_direct = integral of L(w) max(0, n.w) dw.
    let (w, h) = (64u32, 32u32);
    let texels = (0..h)
        .flat_map(|j| {
            (0..w).map(move |i| {
                let spot = if (10..13).contains(&i) && (8..11).contains(&j) {
                    80.0
                } else {
                    0.0
                };
                Vec3::new(0.3 + spot, 0.1 + 0.02 * j as f32 + spot, 0.05 + spot * 0.5)
            })
        })
        .collect();
    let map = EnvMap::from_texels(w, h, texels).unwrap();
    let light = Light::EnvMap {
        map: Arc::new(map),
        path: "t.exr".into(),
        scale: 1.5,
        rotation_deg: 75.0,
    };
    let s = scene(
        TriMesh::default(),
        TriMesh::default(),
        diffuse(0.5),
        0.5,
        TraceLight::from_light(&light),
    );
    for n in [
        Vec3::Y,
        Vec3::new(0.5, 0.3, -0.8).normalize(),
        Vec3::new(-0.7, -0.2, 0.1).normalize(),
    ] {
        // Reference: midpoint quadrature in (theta, phi).
        let (nt, np) = (300, 600);
        let mut want = glam::DVec3::ZERO;
        for a in 0..nt {
            for b in 0..np {
                let th = (a as f64 + 0.5) / nt as f64 * std::f64::consts::PI;
                let ph = (b as f64 + 0.5) / np as f64 * std::f64::consts::TAU;
                let d = Vec3::new(
                    (th.sin() * ph.cos()) as f32,
                    th.cos() as f32,
                    (th.sin() * ph.sin()) as f32,
                );
                let c = n.dot(d).max(0.0) as f64;
                let dw = th.sin()
                    * (std::f64::consts::PI / nt as f64)
                    * (std::f64::consts::TAU / np as f64);
                want += light.environment_radiance(d).as_dvec3() * c * dw;
            }
        }
        let pts: Vec<SurfacePoint> = (0..32)
            .map(|i| SurfacePoint {
                position: Vec3::new(i as f32, 0.0, 0.0),
                normal: n,
                on_object: true,
            })
            .collect();
        let e = s.direct(&pts, &TraceParams::new(512, 9)).unwrap();
        let got = (e.iter().copied().sum::<Vec3>() / e.len() as f32).as_dvec3();
        let rel = ((got - want) / want).abs().max_element();
        assert!(rel < 0.02, "n = {n}: E = {got}, quadrature {want}");
    }
}

#[test]
fn point_light_irradiance_is_i_cos_over_d2_with_shadows() {
    let pos = Vec3::new(0.3, 2.0, -0.4);
    let intensity = Vec3::new(10.0, 20.0, 30.0);
    let light = TraceLight::Point {
        position: pos,
        intensity,
    };
    // A small occluder above x in [2, 3].
    let blocker = quad(Vec3::new(2.5, 1.0, 0.0), Vec3::X * 0.5, Vec3::Z * 0.5);
    let s = scene(blocker, big_floor(), diffuse(0.5), 0.5, light);
    let pts: Vec<SurfacePoint> = (0..16)
        .map(|i| up(Vec3::new(i as f32 * 0.13 - 1.0, 0.0, i as f32 * 0.07)))
        .collect();
    let e = s.direct(&pts, &TraceParams::new(1, 0)).unwrap();
    for (p, e) in pts.iter().zip(&e) {
        let d = pos - p.position;
        let want = intensity * (d.normalize().y / d.length_squared());
        assert!(
            ((*e - want).abs() / want).max_element() < 1e-5,
            "{e} vs {want}"
        );
    }
    // In the blocker's shadow, behind the normal, and at grazing incidence: 0.
    let shadow = up(pos + (Vec3::new(2.5, 1.0, 0.0) - pos) * (pos.y / (pos.y - 1.0)));
    let behind = SurfacePoint {
        normal: -Vec3::Y,
        ..up(Vec3::ZERO)
    };
    let grazing = SurfacePoint {
        position: Vec3::new(0.3, 0.0, 0.0),
        normal: (Vec3::new(0.3, 2.0, -0.4) - Vec3::new(0.3, 0.0, 0.0))
            .cross(Vec3::X)
            .normalize(),
        on_object: false,
    };
    let e = s
        .direct(&[shadow, behind, grazing], &TraceParams::new(1, 0))
        .unwrap();
    assert_eq!(e[0], Vec3::ZERO, "shadowed");
    assert_eq!(e[1], Vec3::ZERO, "behind");
    assert!(
        e[2].is_finite() && e[2].max_element() < 1e-4,
        "grazing {}",
        e[2]
    );
}

// -------------------------------------------------------------- furnace

fn furnace(albedo: f32) -> (TraceScene, Vec<SurfacePoint>) {
    // Flat shading: with interpolated normals a direction sampled about the
    // shading normal can leave through the surface (as in any renderer
    // with shading normals), and the enclosure would not be closed.
    let sphere = flat(&icosphere(2, 1.0, Vec3::ZERO));
    let pts = sphere
        .indices
        .chunks_exact(3)
        .take(48)
        .map(|t| {
            let [a, b, c] = [0, 1, 2].map(|k| sphere.positions[t[k] as usize]);
            SurfacePoint {
                position: (a + b + c) / 3.0,
                normal: -(b - a).cross(c - a).normalize(), // inwards
                on_object: true,
            }
        })
        .collect();
    let s = scene(
        sphere,
        TriMesh::default(),
        diffuse(albedo),
        0.0,
        TraceLight::UniformIrradiance(Vec3::new(1.0, 2.0, 3.0)),
    );
    (s, pts)
}

#[test]
fn furnace_indirect_irradiance_is_the_geometric_series() {
    // Every surface point of a closed sphere receives E_direct = E; light
    // reflected k >= 1 times contributes a^k E, so E_indirect = E a / (1 - a).
    let e = Vec3::new(1.0, 2.0, 3.0);
    for a in [0.3f32, 0.5, 0.8] {
        let (s, pts) = furnace(a);
        let gi = s.indirect(&pts, &TraceParams::new(128, 4)).unwrap();
        let m: Vec3 = gi.iter().copied().sum::<Vec3>() / gi.len() as f32;
        let want = e * (a / (1.0 - a));
        let rel = ((m - want) / want).abs().max_element();
        assert!(rel < 0.02, "albedo {a}: E_indirect {m}, series {want}");
        assert_eq!(s.stats().truncated_paths, 0);
    }
    let (s, pts) = furnace(0.0);
    let gi = s.indirect(&pts, &TraceParams::new(64, 4)).unwrap();
    assert!(
        gi.iter().all(|&g| g == Vec3::ZERO),
        "albedo 0 must give exactly 0"
    );
}

// ----------------------------------------------------------------- SSS

fn medium(sigma_a: Vec3, sigma_s: Vec3, ior: f32) -> Material {
    Material {
        albedo: Vec3::splat(0.8),
        medium: Some(Medium {
            sigma_a,
            sigma_s,
            ior,
        }),
    }
}

/// Points on face centres of `mesh` with outward normals.
fn face_points(mesh: &TriMesh, n: usize) -> Vec<SurfacePoint> {
    let step = (mesh.triangle_count() / n).max(1);
    mesh.indices
        .chunks_exact(3)
        .step_by(step)
        .take(n)
        .map(|t| {
            let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
            SurfacePoint {
                position: (a + b + c) / 3.0,
                normal: (b - a).cross(c - a).normalize(),
                on_object: true,
            }
        })
        .collect()
}

fn sss_sphere(m: Material, light: TraceLight) -> (TraceScene, Vec<SurfacePoint>) {
    let sphere = icosphere(3, 0.5, Vec3::ZERO);
    let pts = face_points(&sphere, 48);
    (scene(sphere, TriMesh::default(), m, 0.0, light), pts)
}

#[test]
fn exposure_finds_the_points_hidden_inside_the_geometry() {
    // A closed sphere with a smaller one inside (interpenetrating parts, as
    // in many meshes): no camera outside sees the inner sphere or the outer
    // one's inner face, so those are hidden; the outside is exposed.
    let outer = icosphere(3, 0.5, Vec3::ZERO);
    let inner = icosphere(2, 0.15, Vec3::new(0.1, 0.0, 0.0));
    let s = scene(
        outer.clone(),
        inner.clone(),
        diffuse(0.5),
        0.5,
        TraceLight::None,
    );
    let params = TraceParams::new(1, 5);
    let outside = face_points(&outer, 32);
    let inside: Vec<SurfacePoint> = outside
        .iter()
        .map(|p| SurfacePoint {
            normal: -p.normal,
            ..*p
        })
        .chain(face_points(&inner, 32))
        .collect();
    let e_out = s.exposure(&outside, 64, &params).unwrap();
    let e_in = s.exposure(&inside, 64, &params).unwrap();
    assert!(e_out.iter().all(|&e| e == 1.0), "{e_out:?}");
    assert!(e_in.iter().all(|&e| e == 0.0), "{e_in:?}");
    // A point on an open floor next to the sphere escapes too.
    assert_eq!(
        s.exposure(&[up(Vec3::new(2.0, -0.5, 0.0))], 64, &params)
            .unwrap(),
        [1.0]
    );
}

#[test]
fn sss_without_absorption_conserves_energy() {
    // A closed convex sphere under a constant sky L, sigma_a = 0: all light
    // that enters leaves, uniformly by symmetry, so L_sss = L (1 - Fbar_ext):
    // L itself for ior 1, and every walk exits (none absorbed, lost or truncated).
    let l = Vec3::new(1.0, 0.5, 0.25);
    let sky = || env_light(EnvMap::constant(32, 16, l), 1.0, 0.0);
    for (sigma_s, ior) in [
        (Vec3::splat(4.0), 1.0f32),
        (Vec3::new(1.0, 4.0, 16.0), 1.0),
        (Vec3::splat(4.0), 1.5),
    ] {
        let (s, pts) = sss_sphere(medium(Vec3::ZERO, sigma_s, ior), sky());
        let v = s.sss(&pts, &TraceParams::new(256, 8)).unwrap();
        let m: Vec3 = v.iter().copied().sum::<Vec3>() / v.len() as f32;
        let fbar = deeplight::reference::sss::fresnel_mean(ior);
        let want = l * (1.0 - fbar);
        let rel = ((m - want) / want).abs().max_element();
        let st = s.stats();
        assert!(
            rel < 0.02,
            "sigma_s {sigma_s}, ior {ior}: L_sss {m} vs {want} ({st})"
        );
        assert_eq!(st.hole_escapes + st.truncated_walks, 0, "{st}");
        if sigma_s.min_element() == sigma_s.max_element() {
            // Grey medium: the walk's weight stays 1, so no walk is ever
            // killed: every one leaves through the boundary. (With chromatic
            // coefficients the spectral weights vary and Russian roulette
            // may stop a walk, unbiased: the mean above still conserves.)
            assert_eq!(st.walks_exited, st.walks, "{st}");
        }
    }
}

#[test]
fn more_absorption_gives_monotonically_less_sss() {
    let light = || TraceLight::Point {
        position: Vec3::new(1.0, 2.0, 0.5),
        intensity: Vec3::splat(5.0),
    };
    let mut prev: Option<Vec3> = None;
    for sa in [0.0f32, 0.3, 1.0, 3.0, 10.0, 100.0] {
        let (s, pts) = sss_sphere(
            medium(Vec3::new(sa, 2.0 * sa, 0.5 * sa), Vec3::splat(5.0), 1.3),
            light(),
        );
        let v = s.sss(&pts, &TraceParams::new(128, 3)).unwrap();
        let m: Vec3 = v.iter().copied().sum::<Vec3>() / v.len() as f32;
        assert!(m.is_finite() && m.min_element() >= 0.0);
        if let Some(p) = prev {
            assert!(
                m.x < p.x && m.y < p.y && m.z < p.z,
                "sigma_a {sa}: {m} not below {p}"
            );
        }
        prev = Some(m);
    }
}

#[test]
fn walks_through_holes_are_counted_not_silent() {
    // The sphere with its top cap removed: walks that leave through the
    // opening find no boundary, stop and are counted; nothing is NaN, and
    // the energy that left through the hole is missing (L_sss < L).
    let mut sphere = icosphere(3, 0.5, Vec3::ZERO);
    let keep: Vec<u32> = sphere
        .indices
        .chunks_exact(3)
        .filter(|t| {
            t.iter()
                .map(|&i| sphere.positions[i as usize].y)
                .sum::<f32>()
                / 3.0
                < 0.35
        })
        .flatten()
        .copied()
        .collect();
    sphere.indices = keep;
    let pts = face_points(&sphere, 48)
        .into_iter()
        .filter(|p| p.position.y < 0.0)
        .collect::<Vec<_>>();
    let l = Vec3::ONE;
    let s = scene(
        sphere,
        TriMesh::default(),
        medium(Vec3::ZERO, Vec3::splat(4.0), 1.0),
        0.0,
        env_light(EnvMap::constant(32, 16, l), 1.0, 0.0),
    );
    let v = s.sss(&pts, &TraceParams::new(64, 1)).unwrap();
    let st = s.stats();
    assert!(v.iter().all(|x| x.is_finite() && x.min_element() >= 0.0));
    assert!(st.hole_escapes > 0, "{st}");
    assert_eq!(
        st.walks,
        st.walks_exited + st.hole_escapes + st.truncated_walks,
        "{st}"
    );
    let m = v.iter().copied().sum::<Vec3>() / v.len() as f32;
    assert!(
        m.max_element() < 0.98,
        "energy through the hole must be missing: {m}"
    );
}

#[test]
fn trapped_walks_hit_the_cap_and_are_counted() {
    // No scattering, no absorption, ior 3: a ray beyond the critical angle
    // in a sphere is trapped by total internal reflection forever.
    let (s, pts) = sss_sphere(
        medium(Vec3::ZERO, Vec3::ZERO, 3.0),
        TraceLight::UniformIrradiance(Vec3::ONE),
    );
    let v = s.sss(&pts[..4], &TraceParams::new(8, 1)).unwrap();
    assert!(v.iter().all(|x| x.is_finite()));
    let st = s.stats();
    assert_eq!(
        st.walks,
        st.walks_exited + st.truncated_walks + st.hole_escapes,
        "{st}"
    );
}

// ------------------------------------------------------------ extremes

#[test]
fn no_nan_or_inf_at_extremes() {
    let sphere = icosphere(2, 0.3, Vec3::new(0.0, 0.3, 0.0));
    let gnd = quad(Vec3::ZERO, Vec3::Z * 2.0, Vec3::X * 2.0);
    // Points: vertices, edge midpoints and face centres of the sphere,
    // ground points (one exactly on the ground's diagonal edge), a grazing
    // normal (perpendicular to the light), under the object.
    let mut pts = Vec::new();
    for t in sphere.indices.chunks_exact(3).step_by(17) {
        let [a, b, c] = [0, 1, 2].map(|k| sphere.positions[t[k] as usize]);
        let n = (b - a).cross(c - a).normalize();
        for p in [a, (a + b) * 0.5, (a + b + c) / 3.0] {
            pts.push(SurfacePoint {
                position: p,
                normal: n,
                on_object: true,
            });
        }
    }
    let light_pos = Vec3::new(1.0, 1.5, 0.2);
    pts.push(up(Vec3::ZERO));
    pts.push(up(Vec3::new(0.5, 0.0, 0.5)));
    pts.push(up(Vec3::new(2.0, 0.0, 2.0)));
    pts.push(SurfacePoint {
        position: Vec3::new(1.0, 0.0, 0.0),
        normal: (light_pos - Vec3::new(1.0, 0.0, 0.0))
            .cross(Vec3::Z)
            .normalize(),
        on_object: false,
    });
    let lights = [
        TraceLight::Point {
            position: light_pos,
            intensity: Vec3::splat(10.0),
        },
        env_light(EnvMap::constant(16, 8, Vec3::splat(2.0)), 1.0, 0.0),
    ];
    let mut configs = Vec::new();
    for albedo in [0.0f32, 1.0] {
        configs.push(diffuse(albedo));
    }
    for sa in [1e-8f32, 1e6] {
        for ior in [1.0f32, 2.0] {
            configs.push(medium(Vec3::splat(sa), Vec3::splat(3.0), ior));
        }
    }
    configs.push(medium(
        Vec3::new(0.0, 1e6, 1.0),
        Vec3::new(0.0, 0.0, 50.0),
        1.3,
    ));
    for m in &configs {
        for light in &lights {
            for g in [0.0f32, 1.0] {
                let s = scene(sphere.clone(), gnd.clone(), *m, g, light.clone());
                let p = TraceParams::new(4, 5);
                let ao = s.ao(&pts, 0.1, &p).unwrap();
                assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
                let mut all = s.direct(&pts, &p).unwrap();
                all.extend(s.indirect(&pts, &p).unwrap());
                if m.medium.is_some() {
                    all.extend(s.sss(&pts, &p).unwrap());
                }
                assert!(
                    all.iter().all(|v| v.is_finite() && v.min_element() >= 0.0),
                    "material {m:?}, ground albedo {g}: {:?}",
                    all.iter().find(|v| !v.is_finite() || v.min_element() < 0.0)
                );
            }
        }
    }
}

// ---------------------------------------------------------- per pixel

fn camera() -> Camera {
    Camera {
        position: Vec3::new(0.0, 0.8, 2.0),
        target: Vec3::new(0.0, 0.3, 0.0),
        fov_y_deg: 40.0,
    }
}

fn settings(effect: Effect, spp: u32, w: u32, h: u32) -> RenderSettings {
    RenderSettings {
        effect,
        spp,
        width: w,
        height: h,
        seed: 7,
        sampler: SamplerKind::Sobol,
        ao_radius: 0.1,
    }
}

#[test]
fn radiance_of_a_lone_plane_is_albedo_over_pi_times_direct() {
    // Nothing to bounce off: each pixel is albedo/pi * I cos / d^2 exactly,
    // pixels above the horizon see nothing (0).
    let (pos, i) = (Vec3::new(0.2, 1.0, 0.3), Vec3::new(3.0, 2.0, 1.0));
    let s = scene(
        TriMesh::default(),
        quad(Vec3::ZERO, Vec3::Z * 2.0, Vec3::X * 2.0),
        diffuse(0.5),
        0.6,
        TraceLight::Point {
            position: pos,
            intensity: i,
        },
    );
    let cam = camera();
    let (w, h) = (24, 16);
    let img = render_image(&s, &cam, &settings(Effect::Radiance, 4, w, h), None, None).unwrap();
    let (mut lit, mut empty) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let (o, d) = cam.primary_ray(x, y, w, h);
            let got = img.at(x, y);
            let t = -o.y / d.y;
            let p = o + d * t;
            if d.y < 0.0 && p.x.abs() < 2.0 && p.z.abs() < 2.0 {
                let to = pos - p;
                let want = 0.6 / PI * i * (to.normalize().y / to.length_squared());
                assert!(
                    ((got - want).abs() / want).max_element() < 1e-3,
                    "({x},{y}): {got} vs {want}"
                );
                lit += 1;
            } else {
                assert_eq!(got, Vec3::ZERO);
                empty += 1;
            }
        }
    }
    assert!(lit > 100 && empty > 10);
}

fn small_scene(m: Material) -> TraceScene {
    scene(
        icosphere(2, 0.3, Vec3::new(0.0, 0.3, 0.0)),
        quad(Vec3::ZERO, Vec3::Z * 2.0, Vec3::X * 2.0),
        m,
        0.5,
        TraceLight::Point {
            position: Vec3::new(1.0, 2.0, 1.0),
            intensity: Vec3::splat(10.0),
        },
    )
}

#[test]
fn same_seed_is_bit_identical_on_one_and_two_threads() {
    let s = small_scene(medium(Vec3::new(0.1, 0.2, 0.4), Vec3::splat(5.0), 1.3));
    let pts = face_points(&icosphere(2, 0.3, Vec3::new(0.0, 0.3, 0.0)), 40);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let p = TraceParams::new(8, 42);
            let ao: Vec<u32> = s
                .ao(&pts, 0.1, &p)
                .unwrap()
                .iter()
                .map(|x| x.to_bits())
                .collect();
            let mut v = s.direct(&pts, &p).unwrap();
            v.extend(s.indirect(&pts, &p).unwrap());
            v.extend(s.sss(&pts, &p).unwrap());
            for e in [Effect::Ao, Effect::Gi, Effect::Sss, Effect::Radiance] {
                v.extend(
                    render_image(&s, &camera(), &settings(e, 4, 20, 12), None, None)
                        .unwrap()
                        .pixels,
                );
            }
            let bits: Vec<[u32; 3]> = v.iter().map(|x| x.to_array().map(f32::to_bits)).collect();
            (ao, bits)
        })
    };
    let (a1, b1) = run(1);
    let (a2, b2) = run(2);
    assert_eq!(a1, a2);
    assert!(b1 == b2, "results differ between 1 and 2 threads");
    // A different seed gives different noise.
    let p = TraceParams::new(8, 43);
    let other = s.indirect(&pts, &p).unwrap();
    assert_ne!(other, s.indirect(&pts, &TraceParams::new(8, 42)).unwrap());
    assert!(b1
        .iter()
        .any(|x| lum(Vec3::from_array(x.map(f32::from_bits))) > 0.0));
}

#[test]
fn bad_input_is_a_clear_error() {
    let s = small_scene(diffuse(0.5));
    let pts = [up(Vec3::ZERO)];
    let p0 = TraceParams::new(0, 1);
    assert_eq!(s.ao(&pts, 0.1, &p0), Err(ReferenceError::ZeroSamples));
    assert_eq!(s.indirect(&pts, &p0), Err(ReferenceError::ZeroSamples));
    assert_eq!(
        s.ao(&pts, 0.0, &TraceParams::new(4, 1)),
        Err(ReferenceError::BadRadius(0.0))
    );
    assert_eq!(
        s.sss(&pts, &TraceParams::new(4, 1)),
        Err(ReferenceError::NoMedium)
    );
    let bad = [SurfacePoint {
        normal: Vec3::ZERO,
        ..up(Vec3::ZERO)
    }];
    assert!(matches!(
        s.ao(&bad, 0.1, &TraceParams::new(4, 1)),
        Err(ReferenceError::BadPoint { index: 0, .. })
    ));
    let cam = camera();
    assert_eq!(
        render_image(&s, &cam, &settings(Effect::Ao, 4, 0, 0), None, None),
        Err(ReferenceError::EmptyImage(0, 0))
    );
    assert_eq!(
        render_image(&s, &cam, &settings(Effect::Gi, 0, 8, 8), None, None),
        Err(ReferenceError::ZeroSamples)
    );
    assert_eq!(
        render_image(&s, &cam, &settings(Effect::Sss, 4, 8, 8), None, None),
        Err(ReferenceError::NoMedium)
    );
    // Lights that give no light: zero intensity, zero scale, a black map.
    for light in [
        TraceLight::None,
        TraceLight::Point {
            position: Vec3::Y,
            intensity: Vec3::ZERO,
        },
        env_light(EnvMap::constant(8, 4, Vec3::ONE), 0.0, 0.0),
        env_light(EnvMap::constant(8, 4, Vec3::ZERO), 1.0, 0.0),
    ] {
        let s = scene(
            icosphere(1, 0.3, Vec3::Y * 0.3),
            TriMesh::default(),
            medium(Vec3::ONE, Vec3::ONE, 1.3),
            0.5,
            light,
        );
        for e in [Effect::Gi, Effect::Sss, Effect::Radiance] {
            assert_eq!(
                render_image(&s, &cam, &settings(e, 4, 8, 8), None, None),
                Err(ReferenceError::NoLight(e))
            );
        }
        assert_eq!(
            s.indirect(&pts, &TraceParams::new(4, 1)),
            Err(ReferenceError::NoLight(Effect::Gi))
        );
        // AO needs no light.
        assert!(render_image(&s, &cam, &settings(Effect::Ao, 4, 8, 8), None, None).is_ok());
    }
    // Bad materials and geometry.
    let bad_m = Material {
        albedo: Vec3::new(1.5, 0.0, 0.0),
        medium: None,
    };
    let geo = FrameGeometry {
        object: icosphere(0, 1.0, Vec3::ZERO),
        ground: TriMesh::default(),
    };
    assert!(matches!(
        TraceScene::new(&geo, &bad_m, &ground(0.5), TraceLight::None),
        Err(ReferenceError::BadMaterial(_))
    ));
    let mut nan = icosphere(0, 1.0, Vec3::ZERO);
    nan.positions[3].x = f32::NAN;
    let geo = FrameGeometry {
        object: nan,
        ground: TriMesh::default(),
    };
    assert!(matches!(
        TraceScene::new(&geo, &diffuse(0.5), &ground(0.5), TraceLight::None),
        Err(ReferenceError::BadGeometry(_))
    ));
    // A raised cancel flag stops the query.
    let cancel = AtomicBool::new(true);
    assert_eq!(
        render_image(
            &s,
            &cam,
            &settings(Effect::Ao, 4, 8, 8),
            Some(&cancel),
            None
        ),
        Err(ReferenceError::Cancelled)
    );
}
