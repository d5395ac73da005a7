//! The scene light as the raster passes see it: a point light (six
//! shadow-map faces) or, for an environment map, a few directional lights
//! found by median-cut sampling of the map (each with one orthographic
//! shadow map). docs/rendering.md describes the choice.

use crate::scene::{env_lookup_direction, EnvMap, Light, Scene};
use crate::util::luminance;
use glam::{Mat4, Vec3, Vec4};

use super::uniforms::MAX_SHADOW_LAYERS;

/// Number of directional lights an environment map is reduced to.
pub const ENV_DIRECTIONAL_LIGHTS: usize = 8;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RasterLight {
    /// Radiant intensity (W/sr) at a point.
    Point { position: Vec3, intensity: Vec3 },
    /// `direction` points towards the light; `irradiance` on a surface facing it.
    Directional { direction: Vec3, irradiance: Vec3 },
}

impl RasterLight {
    /// The frame uniforms' form: (position with w = 1, or direction with
    /// w = 0; intensity or irradiance).
    pub fn uniform(&self) -> (Vec4, Vec3) {
        match *self {
            RasterLight::Point {
                position,
                intensity,
            } => (position.extend(1.0), intensity),
            RasterLight::Directional {
                direction,
                irradiance,
            } => (direction.extend(0.0), irradiance),
        }
    }
}

pub fn raster_lights(scene: &Scene) -> Vec<RasterLight> {
    match &scene.light {
        Light::Point {
            position,
            intensity,
        } => vec![RasterLight::Point {
            position: *position,
            intensity: *intensity,
        }],
        Light::EnvMap {
            map,
            scale,
            rotation_deg,
            ..
        } => median_cut(map, *scale, *rotation_deg, ENV_DIRECTIONAL_LIGHTS)
            .into_iter()
            .map(|(direction, irradiance)| RasterLight::Directional {
                direction,
                irradiance,
            })
            .collect(),
    }
}

const CUT_ROWS: usize = 64;
const CUT_COLS: usize = 128;
/// Median-cut sampling (Debevec 2005) of the sphere of directions into
/// `count` (a power of two) regions of equal luminous power. Each region
/// becomes a directional light at its power-weighted centroid carrying the
/// region's integral of radiance over solid angle (its irradiance at normal
/// incidence), so a diffuse surface receives the same total irradiance.
///
/// The map's radiance is `scale * map.radiance_rotated(d, rotation_deg)`
/// (`Light::EnvMap`). Every texel's power (radiance x solid angle) goes to
/// the cell of its direction, so the lights carry the whole map: reading
/// the map at the cells' centres instead missed 19% of the studio map's
/// power, whose lights are a few texels wide. A region of one cell is not
/// cut further, so a map whose power sits in a few texels may give fewer
/// than `count` lights.
pub fn median_cut(map: &EnvMap, scale: f32, rotation_deg: f32, count: usize) -> Vec<(Vec3, Vec3)> {
    use std::f32::consts::PI;
    let d_theta = PI / CUT_ROWS as f32;
    let d_phi = 2.0 * PI / CUT_COLS as f32;
    // (power-weighted direction sum, power) per cell.
    let mut sums = vec![(Vec3::ZERO, Vec3::ZERO); CUT_ROWS * CUT_COLS];
    let texel_area = (2.0 * PI / map.width as f32) * (PI / map.height as f32);
    for j in 0..map.height {
        let v = (j as f32 + 0.5) / map.height as f32;
        let solid_angle = (v * PI).sin() * texel_area;
        for i in 0..map.width {
            let u = (i as f32 + 0.5) / map.width as f32;
            let p = map.texel(i, j) * (scale.max(0.0) * solid_angle);
            if p == Vec3::ZERO {
                continue;
            }
            let dir = env_lookup_direction(EnvMap::direction_of_uv(u, v), -rotation_deg);
            let (cu, cv) = EnvMap::uv_of_direction(dir);
            let r = ((cv * CUT_ROWS as f32) as usize).min(CUT_ROWS - 1);
            let c = ((cu * CUT_COLS as f32) as usize).min(CUT_COLS - 1);
            let cell = &mut sums[r * CUT_COLS + c];
            cell.0 += dir * luminance(p);
            cell.1 += p;
        }
    }
    let cells: Vec<(Vec3, Vec3)> = sums
        .iter()
        .enumerate()
        .map(|(k, &(weighted_dir, power))| {
            let (r, c) = (k / CUT_COLS, k % CUT_COLS);
            let centre = EnvMap::direction_of_uv(
                (c as f32 + 0.5) / CUT_COLS as f32,
                (r as f32 + 0.5) / CUT_ROWS as f32,
            );
            (weighted_dir.try_normalize().unwrap_or(centre), power)
        })
        .collect();
    let cell = |r: usize, c: usize| &cells[r * CUT_COLS + c];

    type Region = (usize, usize, usize, usize);
    // The median cut of a region: across its longer side, at half its power.
    let cut = |&(r0, r1, c0, c1): &Region| -> [Region; 2] {
        let mid_theta = ((r0 + r1) as f32 * 0.5) * d_theta;
        let height = (r1 - r0) as f32 * d_theta;
        let width = (c1 - c0) as f32 * d_phi * mid_theta.sin();
        let split_rows = height >= width && r1 - r0 > 1 || c1 - c0 <= 1;
        let lines: Vec<f32> = if split_rows {
            (r0..r1)
                .map(|r| (c0..c1).map(|c| luminance(cell(r, c).1)).sum())
                .collect()
        } else {
            (c0..c1)
                .map(|c| (r0..r1).map(|r| luminance(cell(r, c).1)).sum())
                .collect()
        };
        let total: f32 = lines.iter().sum();
        let mut acc = 0.0;
        let mut split = 1;
        for (i, w) in lines.iter().enumerate() {
            acc += w;
            if acc >= total * 0.5 {
                split = (i + 1).clamp(1, lines.len() - 1);
                break;
            }
        }
        if split_rows {
            [(r0, r0 + split, c0, c1), (r0 + split, r1, c0, c1)]
        } else {
            [(r0, r1, c0, c0 + split), (r0, r1, c0 + split, c1)]
        }
    };
    // The first cut is the horizon: the ground (y = 0) hides what is below
    // it from the object, and a region straddling it puts its light at a
    // centroid that the ground shadows whole although part of it shines
    // above (`bench env-lights` on envmap.toml: the object's E_direct from
    // 8 lights went from -23% to -11% of the path tracer's). Then every
    // region is cut at its median, level by level, until `count`.
    let mut regions: Vec<Region> = if count >= 2 {
        vec![
            (0, CUT_ROWS / 2, 0, CUT_COLS),
            (CUT_ROWS / 2, CUT_ROWS, 0, CUT_COLS),
        ]
    } else {
        vec![(0, CUT_ROWS, 0, CUT_COLS)]
    };
    while regions.len() < count {
        let mut next = Vec::with_capacity(2 * regions.len());
        for (k, region) in regions.iter().enumerate() {
            let &(r0, r1, c0, c1) = region;
            // A single cell cannot be cut; once a cut would pass `count`,
            // the remaining regions stay whole.
            if r1 - r0 == 1 && c1 - c0 == 1 || next.len() + regions.len() - k >= count {
                next.push(*region);
            } else {
                next.extend(cut(region));
            }
        }
        if next.len() == regions.len() {
            break;
        }
        regions = next;
    }
    regions
        .into_iter()
        .map(|(r0, r1, c0, c1)| {
            let mut power = Vec3::ZERO;
            let mut centroid = Vec3::ZERO;
            for r in r0..r1 {
                for c in c0..c1 {
                    let (dir, p) = *cell(r, c);
                    power += p;
                    centroid += dir * luminance(p);
                }
            }
            let direction = if centroid.length_squared() > 0.0 {
                centroid.normalize()
            } else {
                // A black region: its geometric centre (it carries no power).
                cell((r0 + r1) / 2, (c0 + c1) / 2).0
            };
            (direction, power)
        })
        .collect()
}

/// World -> clip transforms of the shadow-map layers of `lights`, and the
/// (first layer, layer count) of each light.
pub fn shadow_views(lights: &[RasterLight], bounds: (Vec3, Vec3)) -> (Vec<Mat4>, Vec<(u32, u32)>) {
    let (lo, hi) = bounds;
    let center = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-3);
    let corners: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let mut views = Vec::new();
    let mut ranges = Vec::new();
    for light in lights {
        let first = views.len() as u32;
        match *light {
            RasterLight::Point { position, .. } => {
                let far = corners
                    .iter()
                    .map(|c| c.distance(position))
                    .fold(0.0f32, f32::max)
                    * 1.05
                    + 0.1;
                // A little wider than 90 degrees so PCF taps at a face edge stay inside.
                let proj = glam::camera::rh::proj::vulkan::perspective(
                    2.0 * 1.05f32.atan(),
                    1.0,
                    0.01,
                    far,
                );
                let faces = [
                    (Vec3::X, Vec3::Y),
                    (Vec3::NEG_X, Vec3::Y),
                    (Vec3::Y, Vec3::Z),
                    (Vec3::NEG_Y, Vec3::Z),
                    (Vec3::Z, Vec3::Y),
                    (Vec3::NEG_Z, Vec3::Y),
                ];
                for (axis, up) in faces {
                    views.push(
                        proj * glam::camera::rh::view::look_at_mat4(position, position + axis, up),
                    );
                }
            }
            RasterLight::Directional { direction, .. } => {
                let up = if direction.y.abs() > 0.99 {
                    Vec3::Z
                } else {
                    Vec3::Y
                };
                let eye = center + direction * (2.0 * radius);
                let view = glam::camera::rh::view::look_at_mat4(eye, center, up);
                let proj = glam::camera::rh::proj::vulkan::orthographic(
                    -radius,
                    radius,
                    -radius,
                    radius,
                    0.0,
                    4.0 * radius,
                );
                views.push(proj * view);
            }
        }
        ranges.push((first, views.len() as u32 - first));
    }
    debug_assert!(views.len() <= MAX_SHADOW_LAYERS);
    (views, ranges)
}

/// One row of [`env_light_accuracy`]: the object's mean direct irradiance
/// (luminance, W/m²) from `lights` median-cut lights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvLightRow {
    /// Lights asked for, and the lights the map gave.
    pub count: usize,
    pub lights: usize,
    /// Without occlusion: Σ E_i max(0, n·d_i).
    pub unshadowed: f32,
    /// Each light's visibility traced exactly (what perfect shadow maps give).
    pub shadowed: f32,
}

/// What [`env_light_accuracy`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvLightReport {
    pub rows: Vec<EnvLightRow>,
    /// The path tracer's E_direct (occluded), mean luminance.
    pub exact: f32,
    /// The map's irradiance without occlusion, mean luminance.
    pub exact_unshadowed: f32,
}

/// How well `counts` median-cut lights stand in for the scene's env map at
/// `points` object points at time `t`: their mean direct irradiance without
/// and with occlusion, and the path tracer's exact E_direct (`spp` light
/// samples) and unoccluded irradiance (the map integrated over its texels).
/// What `deeplight bench env-lights` prints; `ENV_DIRECTIONAL_LIGHTS` is
/// chosen from it and the frame cost (docs/rendering.md). None when the
/// scene's light is not an environment map.
pub fn env_light_accuracy(
    scene: &Scene,
    t: f32,
    points: usize,
    spp: u32,
    counts: &[usize],
) -> Result<Option<EnvLightReport>, crate::reference::ReferenceError> {
    use crate::reference::{SurfacePoint, TraceParams, TraceScene};
    let Light::EnvMap {
        map,
        scale,
        rotation_deg,
        ..
    } = &scene.light
    else {
        return Ok(None);
    };
    let geometry = scene.geometry_at(t);
    let pts: Vec<SurfacePoint> =
        crate::points::surface::sample_surface(&geometry.object, points, 7)
            .iter()
            .map(|s| {
                let (position, normal) = s.evaluate(&geometry.object);
                SurfacePoint {
                    position,
                    normal,
                    on_object: true,
                }
            })
            .collect();
    let n = pts.len().max(1) as f32;
    let mean = |v: &[Vec3]| v.iter().map(|e| luminance(*e)).sum::<f32>() / n;
    let exact = mean(&TraceScene::from_scene(scene, t)?.direct(&pts, &TraceParams::new(spp, 1))?);
    // Every cell as its own light: the unoccluded irradiance to within the
    // cells' 2.8 degrees.
    let texel_lights = median_cut(map, *scale, *rotation_deg, usize::MAX);
    let unshadowed = |lights: &[(Vec3, Vec3)]| {
        pts.iter()
            .map(|p| {
                lights
                    .iter()
                    .map(|(d, e)| luminance(*e) * p.normal.dot(*d).max(0.0))
                    .sum::<f32>()
            })
            .sum::<f32>()
            / n
    };
    let exact_unshadowed = unshadowed(&texel_lights);
    let mut rows = Vec::new();
    for &count in counts {
        let lights = median_cut(map, *scale, *rotation_deg, count);
        let mut shadowed = 0.0;
        for &(direction, irradiance) in &lights {
            // A point light 10^4 units away along the direction: its
            // direction and irradiance vary by 1e-4 over the scene.
            let far = 1.0e4f32;
            let mut one = scene.clone();
            one.light = Light::Point {
                position: direction * far,
                intensity: irradiance * far * far,
            };
            let lit = TraceScene::from_scene(&one, t)?.direct(&pts, &TraceParams::new(1, 1))?;
            shadowed += mean(&lit);
        }
        rows.push(EnvLightRow {
            count,
            lights: lights.len(),
            unshadowed: unshadowed(&lights),
            shadowed,
        });
    }
    Ok(Some(EnvLightReport {
        rows,
        exact,
        exact_unshadowed,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `width x height` map of `radiance` at the texel centres.
    fn map_of(width: u32, height: u32, radiance: impl Fn(Vec3) -> Vec3) -> EnvMap {
        let texels = (0..width * height)
            .map(|k| {
                let u = ((k % width) as f32 + 0.5) / width as f32;
                let v = ((k / width) as f32 + 0.5) / height as f32;
                radiance(EnvMap::direction_of_uv(u, v))
            })
            .collect();
        EnvMap::from_texels(width, height, texels).unwrap()
    }

    #[test]
    fn median_cut_of_a_constant_sky_conserves_irradiance() {
        let lights = median_cut(&EnvMap::constant(256, 128, Vec3::splat(2.0)), 1.0, 0.0, 8);
        assert_eq!(lights.len(), 8);
        let total: Vec3 = lights.iter().map(|l| l.1).sum();
        // Integral of L over the sphere = 4 pi L.
        let expected = 4.0 * std::f32::consts::PI * 2.0;
        assert!((total.x - expected).abs() < 1e-2 * expected, "{total}");
        // Irradiance on an up-facing unoccluded surface: pi L. Eight lights
        // for a uniform sky is the worst case of the approximation (large
        // regions straddle the horizon): measured 16% too high.
        let up: f32 = lights.iter().map(|(d, e)| e.x * d.y.max(0.0)).sum();
        let expected_up = std::f32::consts::PI * 2.0;
        assert!(
            (up - expected_up).abs() < 0.2 * expected_up,
            "{up} vs {expected_up}"
        );
    }

    /// A sun far smaller than a cell (0.8 degrees across, a cell is 2.8):
    /// its power is counted in full, with the map's scale, whatever the
    /// rotation; cutting further than the cells allow neither panics nor
    /// gives more lights than asked for.
    #[test]
    fn median_cut_counts_a_sun_smaller_than_a_cell() {
        let sun = Vec3::new(0.21, 0.9, -0.37).normalize();
        let cos_radius = (0.4f32).to_radians().cos();
        let map = map_of(1024, 512, |d| {
            if d.dot(sun) > cos_radius {
                Vec3::splat(5.0e4)
            } else {
                Vec3::splat(0.05)
            }
        });
        let expected = 4.0 * std::f32::consts::PI * map.mean_radiance().x * 3.0;
        assert!(
            expected > 3.0 * 0.05 * 4.0 * std::f32::consts::PI * 2.0,
            "no sun"
        );
        for (count, rotation) in [(8, 0.0), (64, 37.0), (1024, 200.0)] {
            let lights = median_cut(&map, 3.0, rotation, count);
            assert!(lights.len() <= count, "{} lights for {count}", lights.len());
            let total: f32 = lights.iter().map(|l| l.1.x).sum();
            assert!(
                (total - expected).abs() < 1e-3 * expected,
                "{count} lights: total {total} vs {expected}"
            );
            let brightest = lights
                .iter()
                .max_by(|a, b| a.1.x.total_cmp(&b.1.x))
                .unwrap();
            let rotated_sun = env_lookup_direction(sun, -rotation);
            assert!(brightest.0.dot(rotated_sun) > 0.999, "{:?}", brightest.0);
        }
    }

    /// A sky bright in a band across the horizon (y in -0.1..0.25), as a
    /// studio's walls: whole-sphere cuts made a region straddling the
    /// horizon, whose light sat at its centroid just below it, where the
    /// ground shadows it whole, with light from above in it. With the
    /// horizon as the first cut, the upper band's power (5/7) comes from
    /// lights clearly above it.
    #[test]
    fn median_cut_keeps_light_above_the_horizon_above_it() {
        let map = map_of(512, 256, |d| {
            if (-0.1..0.25).contains(&d.y) {
                Vec3::splat(4.0)
            } else {
                Vec3::ZERO
            }
        });
        let lights = median_cut(&map, 1.0, 0.0, 8);
        assert_eq!(lights.len(), 8);
        let total: f32 = lights.iter().map(|l| l.1.x).sum();
        let above: f32 = lights
            .iter()
            .filter(|(d, _)| d.y > 0.02)
            .map(|l| l.1.x)
            .sum();
        assert!(
            (above / total - 2.5 / 3.5).abs() < 0.01,
            "{above} of {total} from lights above the horizon: {lights:?}"
        );
    }

    #[test]
    fn median_cut_finds_a_sun() {
        let sun = Vec3::new(0.3, 0.8, -0.5).normalize();
        let map = map_of(256, 128, |d| {
            if d.dot(sun) > 0.995 {
                Vec3::splat(1000.0)
            } else {
                Vec3::splat(0.01)
            }
        });
        let lights = median_cut(&map, 1.0, 0.0, 8);
        let brightest = lights
            .iter()
            .max_by(|a, b| a.1.x.total_cmp(&b.1.x))
            .unwrap();
        assert!(brightest.0.dot(sun) > 0.99, "{:?}", brightest.0);
    }

    #[test]
    fn point_light_faces_cover_every_direction() {
        let light = RasterLight::Point {
            position: Vec3::new(0.5, 2.0, 0.5),
            intensity: Vec3::ONE,
        };
        let (views, ranges) = shadow_views(&[light], (Vec3::splat(-2.0), Vec3::splat(2.0)));
        assert_eq!(ranges, vec![(0, 6)]);
        // A point seen along each face's axis lands inside that face's frustum.
        let faces = [
            Vec3::X,
            Vec3::NEG_X,
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::Z,
            Vec3::NEG_Z,
        ];
        for (i, axis) in faces.iter().enumerate() {
            let p = Vec3::new(0.5, 2.0, 0.5) + *axis + axis.any_orthonormal_vector() * 0.99;
            let clip = views[i] * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            assert!(
                clip.w > 0.0 && ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0,
                "face {i}: {ndc}"
            );
            assert!((0.0..=1.0).contains(&ndc.z));
        }
    }
}
