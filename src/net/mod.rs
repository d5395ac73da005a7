//! The network (docs/learned-shading.md) in candle: Monte Carlo convolution,
//! the f3D encoder-decoder, the f2D gather, the ablations, parameters,
//! training and the weights file.

pub mod fused;
pub mod layers;
pub mod mcconv;
pub mod model;
pub mod pairs;
pub mod params;

pub use model::{Effect, NetConfig, NetGeometry, Network, Variant};
pub use params::Params;
pub mod dataset;
pub mod features;
pub mod train;

pub use dataset::ObjectRecord;
pub use train::{StepTimes, TrainOptions, Trainer};
pub mod weights;
