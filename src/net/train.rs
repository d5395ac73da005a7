//! Training: one object per step — Poisson-subsample L0 at a random r0 in
//! the slider's range, the other points are the query "pixels", L2 loss on
//! them; Adam; random rotation about +Y (positions and normals together).

use super::dataset::ObjectRecord;
use super::features::{prepare, Prepared};
use super::model::{NetConfig, Network};
use super::params::Params;
use crate::util::rng::Pcg32;
use candle_core::{DType, Result, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};

#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub epochs: usize,
    pub lr: f64,
    /// The learning rate is multiplied by `lr_decay` every `decay_every` epochs.
    pub lr_decay: f64,
    pub decay_every: usize,
    /// r0 is drawn uniformly from this range at every step.
    pub r0_range: (f32, f32),
    pub max_queries: usize,
    pub seed: u64,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            epochs: 20,
            lr: 0.005,
            lr_decay: 0.7,
            decay_every: 10,
            r0_range: (0.01, 0.02),
            max_queries: 4000,
            seed: 1,
        }
    }
}

pub struct Trainer {
    pub net: Network,
    pub params: Params,
    opt: AdamW,
    rng: Pcg32,
    pub options: TrainOptions,
    pub steps: usize,
}

/// Mean squared error of the normalised prediction.
pub fn mse(pred: &Tensor, target: &Tensor) -> Result<Tensor> {
    (pred - target)?.sqr()?.mean_all()
}

impl Trainer {
    pub fn new(config: NetConfig, options: TrainOptions, dtype: DType) -> Result<Trainer> {
        let mut params = Params::new(dtype, options.seed);
        let net = Network::new(config, &mut params)?;
        let opt = AdamW::new(
            params.vars(),
            ParamsAdamW {
                lr: options.lr,
                weight_decay: 0.0,
                ..Default::default()
            },
        )?;
        Ok(Trainer {
            net,
            params,
            opt,
            rng: Pcg32::new(options.seed, 77),
            options,
            steps: 0,
        })
    }

    fn random_prepare(&mut self, rec: &ObjectRecord) -> Result<Prepared> {
        let (lo, hi) = self.options.r0_range;
        let r0 = lo + (hi - lo) * self.rng.next_f32();
        let rotation = self.rng.next_f32() * std::f32::consts::TAU;
        prepare(
            &self.net.config,
            rec,
            r0,
            self.options.max_queries,
            rotation,
            self.params.dtype,
        )
    }

    /// One optimisation step on `rec`; returns the loss before the step.
    pub fn step(&mut self, rec: &ObjectRecord) -> Result<f32> {
        let p = self.random_prepare(rec)?;
        let pred = self.net.forward(&p.x0, &p.q, &p.geometry, true)?;
        let loss = mse(&pred, &p.target)?;
        self.opt.backward_step(&loss)?;
        self.steps += 1;
        loss.to_dtype(DType::F32)?.to_scalar::<f32>()
    }

    pub fn set_epoch(&mut self, epoch: usize) {
        let k = (epoch / self.options.decay_every.max(1)) as i32;
        self.opt
            .set_learning_rate(self.options.lr * self.options.lr_decay.powi(k));
    }

    /// Mean normalised MSE over `records` at a fixed r0 (inference mode).
    pub fn evaluate(&self, records: &[ObjectRecord], r0: f32) -> Result<f32> {
        let mut total = 0.0;
        for rec in records {
            let p = prepare(
                &self.net.config,
                rec,
                r0,
                self.options.max_queries,
                0.0,
                self.params.dtype,
            )?;
            let pred = self.net.forward(&p.x0, &p.q, &p.geometry, false)?;
            total += mse(&pred, &p.target)?
                .to_dtype(DType::F32)?
                .to_scalar::<f32>()?;
        }
        Ok(total / records.len().max(1) as f32)
    }
}
