//! The network's architecture numbers ([`NetConfig`]: radii, sizes, the
//! gather window, the output activation) and the small formulas the CPU
//! network and the GPU passes must agree on. Plain data: the renderer reads
//! it without the training framework.

use super::effect::{Effect, Variant};

/// The output layer's activation (`NetConfig::bounded_output`); the GPU's
/// net_gather.comp and net_point.comp mirror it (their `OUTPUT` constant).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputActivation {
    Linear = 0,
    Sigmoid = 1,
    Softplus = 2,
}

impl OutputActivation {
    pub fn name(self) -> &'static str {
        match self {
            OutputActivation::Linear => "linear",
            OutputActivation::Sigmoid => "sigmoid",
            OutputActivation::Softplus => "softplus",
        }
    }
}

impl NetConfig {
    /// The activation a bounded output of this effect uses.
    pub fn output_activation_when_bounded(&self) -> OutputActivation {
        match self.effect {
            Effect::Ao => OutputActivation::Sigmoid,
            _ => OutputActivation::Softplus,
        }
    }

    pub fn output_activation(&self) -> OutputActivation {
        match (self.bounded_output, self.effect) {
            (false, _) => OutputActivation::Linear,
            (true, Effect::Ao) => OutputActivation::Sigmoid,
            (true, _) => OutputActivation::Softplus,
        }
    }
}

/// Radii and sizes of the architecture (world units of the unit-size scene).
#[derive(Debug, Clone, PartialEq)]
pub struct NetConfig {
    pub effect: Effect,
    pub variant: Variant,
    /// Kernel-MLP block size B.
    pub block: usize,
    /// Latent channels nc.
    pub latent: usize,
    /// KDE bandwidth (relative to the conv radius) in f3D and in f2D.
    pub h3d: f32,
    pub h2d: f32,
    /// Poisson radii of L1, L2, L3 (L0's radius r0 is a run-time knob).
    pub level_radii: [f32; 3],
    /// The L0 conv radius is this multiple of r0 (0.025 at r0 = 0.01).
    pub conv0_factor: f32,
    /// Radii of: pool L0->L1, conv L1, pool L1->L2, conv L2, pool L2->L3,
    /// conv L3, up L3->L2, up L2->L1, up L1->L0.
    pub conv_radii: [f32; 9],
    /// Receptive radius of the gather f2D (and of the 3D-only splat).
    pub gather_radius: f32,
    /// The gather's kernel is multiplied by (1 - |d|²)² (d: the offset over
    /// the radius), so a point's term fades to 0 as it reaches the radius
    /// and f2D is a continuous function of the pixel's position. Weights
    /// trained before the window existed have none (false).
    pub gather_window: bool,
    /// Side of the ground square the training points covered: the renderer
    /// samples the same patch ([`GROUND_PATCH`]).
    pub ground_patch: f32,
    /// The output layer keeps the effect physically valid: AO through a
    /// sigmoid (in (0, 1)), GI and SSS through a softplus (>= 0), so
    /// training sees the bound instead of a clamp hiding the error after
    /// it. Weights from before it have a linear output (false).
    pub bounded_output: bool,
    /// f3D's batch norms normalise each object's points by their own
    /// statistics at inference too (instance norm), as training's
    /// one-object batches do, instead of by running statistics averaged
    /// over every object and r0 (whose mismatch doubles the error at the
    /// ends of the r0 range: docs/training.md). Weights from before it fold
    /// the running statistics into the 1x1 layers (false).
    pub instance_norm: bool,
    /// The ground patch the renderer samples for an instance-norm network,
    /// chosen by measurement when the weights were exported (`export
    /// --render-patch`; metadata `render_patch`). None: the renderer's rule
    /// (`render::point_cloud::sampled_patch`).
    pub render_patch: Option<f32>,
    /// AO only: f2D's query attributes end with the point-based occlusion
    /// of the raw surface samples within this radius (the AO radius the
    /// network was trained at; `points::occlusion`, metadata
    /// `occlusion_radius`). None: no such attribute (every earlier file).
    pub occlusion_radius: Option<f32>,
    /// AO with `occlusion_radius` only: one more attribute after it, the
    /// horizon estimate over the same samples (`points::occlusion`,
    /// [`HORIZON_BINS`] azimuth bins; metadata `occlusion_horizon_bins`).
    pub occlusion_horizon: bool,
}

/// Azimuth bins of the occlusion input's horizon estimate.
pub const HORIZON_BINS: usize = 8;

/// The smallest ground patch training draws (its ground sides start at 1).
pub const MIN_TRAINED_PATCH: f32 = 1.0;

impl NetConfig {
    /// The ground patches the renderer may sample for this network: from
    /// the smallest training drew to the trained one (`render_patch` must
    /// lie in it; the renderer's own rule is clamped to it).
    pub fn patch_range(&self) -> (f32, f32) {
        (MIN_TRAINED_PATCH.min(self.ground_patch), self.ground_patch)
    }

    pub fn new(effect: Effect, variant: Variant) -> NetConfig {
        NetConfig {
            effect,
            variant,
            block: 8,
            latent: 8,
            h3d: 0.25,
            h2d: 0.2,
            level_radii: [0.05, 0.15, 0.5],
            conv0_factor: 2.5,
            conv_radii: [0.05, 0.1, 0.2, 0.2, 0.4, 1.0, 0.4, 0.2, 0.1],
            gather_radius: 0.05,
            gather_window: true,
            ground_patch: GROUND_PATCH,
            bounded_output: true,
            instance_norm: false,
            render_patch: None,
            occlusion_radius: None,
            occlusion_horizon: false,
        }
    }

    /// Per-query attributes f2D concatenates: the effect's, plus the
    /// occlusion attributes where the network takes them.
    pub fn query_inputs(&self) -> usize {
        self.effect.query_inputs() + self.occlusion_inputs()
    }

    /// The occlusion attributes at the end of the query's: the form-factor
    /// sum, then the horizon (0, 1 or 2).
    pub fn occlusion_inputs(&self) -> usize {
        usize::from(self.occlusion_radius.is_some())
            + usize::from(self.occlusion_radius.is_some() && self.occlusion_horizon)
    }
}

/// Queries f2D's batch norms take their statistics from at inference with
/// instance norm: as many as training's per-object batch (`--max-queries`).
pub const STAT_QUERIES: u32 = 2000;

/// The surface samples (of `samples`) that are f2D's statistics queries:
/// every k-th, k = ceil(samples / STAT_QUERIES), except those in L0
/// (`l0`, sample ids), as training takes its queries from the samples
/// outside L0 (mirrored by net_gather.comp's STATS mode, which finds an L0
/// member by the L0 point at its exact position).
pub fn stat_query_ids(samples: u32, l0: &[u32]) -> Vec<u32> {
    let stride = samples.div_ceil(STAT_QUERIES).max(1);
    let l0: std::collections::HashSet<u32> = l0.iter().copied().collect();
    (0..samples)
        .step_by(stride as usize)
        .filter(|i| !l0.contains(i))
        .collect()
}

/// The kernel width of a convolution of radius `r` with relative bandwidth
/// `h` over a level of Poisson radius `level_radius`: h r, but never below
/// the level's point spacing (else the estimate sees no neighbours).
pub fn kernel_width(r: f32, h: f32, level_radius: f32) -> f32 {
    (h * r).max(level_radius)
}

/// The gather's kernel window at squared relative distance `d2` (mirrored
/// by net_gather.comp).
pub fn gather_window(d2: f32) -> f32 {
    let t = (1.0 - d2).max(0.0);
    t * t
}

/// The weight of the no-geometry value (`Effect::empty_splat_value`) in
/// the 3D-only splat's average, against point weights of at most 1: small
/// enough to be invisible where L0 points are in reach (a splat's total is
/// of order 1), and it makes the splat continuous where the last point
/// leaves the radius (a switch to the fallback would jump).
pub const SPLAT_FALLBACK_WEIGHT: f32 = 1e-3;

/// Side of the ground square around the object that gets surface samples,
/// in the bake and, for weights trained on such a bake, in the renderer
/// (`NetConfig::ground_patch`; the ground beyond it still shades and
/// bounces light in the path tracer). `deeplight bench ground-reach`: on the
/// default scene a 4x4 ground gives 94% of an unbounded ground's GI on the
/// object (2x2: 77%), under the studio map 97% (docs/training.md).
pub const GROUND_PATCH: f32 = 4.0;

/// The patch of weights trained before it was recorded.
pub const LEGACY_GROUND_PATCH: f32 = 2.0;

/// Whether `r0` is a level-0 Poisson radius the program accepts: finite and
/// in (0, 1] of the unit-size scene (the viewer's slider spans 0.005-0.05).
/// The viewer, render, bench, eval and train options all check it here.
pub fn is_valid_r0(r0: f32) -> bool {
    r0.is_finite() && r0 > 0.0 && r0 <= 1.0
}
