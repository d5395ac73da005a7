//! GPU point-cloud passes against their CPU references (lavapipe, validation on).

mod common;

use common::gpu::{cmd_copy_buffer, cmd_host_read_barrier, readback};
use common::*;
use deeplight::gpu::one_shot;
use deeplight::graph::FrameGraph;
use deeplight::points::LEGACY_GROUND_PATCH;
use deeplight::render::point_cloud::{scene_samples, PointCloudPass};
use deeplight::render::point_layouts::{CloudPoint, PART_GROUND, PART_OBJECT};
use deeplight::render::scene_geometry::SceneGeometry;

/// The evaluated samples equal SurfaceSample::evaluate on the CPU at every
/// animation time, and the ground samples cover the trained patch.
#[test]
fn point_cloud_matches_cpu_evaluation() {
    let scene = scene("default.toml");
    let ctx = context();
    let samples = scene_samples(&scene, 5000, 3, LEGACY_GROUND_PATCH);
    assert_eq!(samples.len(), 5000);
    let n_ground = samples.iter().filter(|s| s.part == PART_GROUND).count();
    assert!(
        n_ground > 500 && n_ground < 4500,
        "{n_ground} ground samples"
    );
    let mut geometry = SceneGeometry::new(&ctx, &scene).unwrap();
    let mut pass = PointCloudPass::create(&ctx, &geometry, &samples).unwrap();
    let readback = readback(&ctx, "test readback", pass.points.size);
    for frame in [0usize, 4, 9] {
        let t = scene.time_of_frame(frame);
        let g = scene.geometry_at(t);
        geometry.update(&g).unwrap();
        one_shot(&ctx, |cmd| {
            let mut graph = FrameGraph::begin(&ctx, cmd, None);
            graph.run(cmd, &mut pass, &());
            graph.finish(cmd);
            cmd_copy_buffer(&ctx, cmd, &pass.points, &readback);
            cmd_host_read_barrier(&ctx, cmd);
            Ok(())
        })
        .unwrap();
        let gpu: &[CloudPoint] =
            bytemuck::cast_slice(&readback.read_bytes().unwrap()[..samples.len() * 32]);
        let mut worst_p = 0.0f32;
        let mut worst_n = 0.0f32;
        for (s, p) in samples.iter().zip(gpu) {
            let (cp, cn) = if s.part == PART_OBJECT {
                evaluate_on_object(s, &g.object)
            } else {
                assert!(
                    s.u.abs() <= LEGACY_GROUND_PATCH * 0.5
                        && s.v.abs() <= LEGACY_GROUND_PATCH * 0.5
                );
                (glam::Vec3::new(s.u, 0.0, s.v), glam::Vec3::Y)
            };
            worst_p = worst_p.max(
                (glam::Vec3::from_slice(&p.position[..3]) - cp)
                    .abs()
                    .max_element(),
            );
            worst_n = worst_n.max(
                (glam::Vec3::from_slice(&p.normal[..3]) - cn)
                    .abs()
                    .max_element(),
            );
            assert_eq!(p.position[3], s.part as f32);
        }
        assert!(
            worst_p < 1e-6 && worst_n < 1e-5,
            "frame {frame}: position error {worst_p}, normal error {worst_n}"
        );
    }
    drop(pass);
    drop(geometry);
    drop(ctx);
    assert_no_validation_errors();
}
