//! Training: one object per step — Poisson-subsample L0 at a random r0 in
//! the slider's range, the other points are the query "pixels", L2 loss on
//! them; Adam; random rotation about +Y (positions and normals together).

use super::dataset::ObjectRecord;
use super::features::{prepare, prepare_geometry, Prepared, PreparedGeometry};
use super::model::{NetConfig, Network};
use super::params::Params;
use crate::util::rng::Pcg32;
use candle_core::{DType, Result, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use std::sync::Arc;
use std::time::Instant;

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
    /// A geometry (object, r0 draw) serves this many consecutive epochs,
    /// each visit at a new rotation, before a new r0 is drawn (1: every
    /// step draws anew).
    pub geometry_reuse: usize,
    /// Bytes the cached geometries may hold; objects past it are rebuilt
    /// at every visit.
    pub geometry_cache_bytes: usize,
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
            geometry_reuse: 1,
            geometry_cache_bytes: 0,
        }
    }
}

/// What one training step did and where its time went (seconds).
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimes {
    pub loss: f32,
    pub queries: usize,
    /// (centre, neighbour) pairs over every convolution and the gather.
    pub pairs: usize,
    /// Poisson levels, densities and pair lists (CPU geometry).
    pub prepare: f64,
    pub forward: f64,
    pub backward: f64,
    /// The optimiser's update.
    pub update: f64,
}

crate::util::fields::add_fields!(
    /// Adds `other`'s counts and times (not its loss): totals over steps.
    pub fn add for StepTimes { queries, pairs, prepare, forward, backward, update }
);

pub struct Trainer {
    pub net: Network,
    pub params: Params,
    opt: AdamW,
    rng: Pcg32,
    pub options: TrainOptions,
    pub steps: usize,
    /// Per object key: the epoch its geometry was built in, and the geometry.
    cache: std::collections::HashMap<usize, (usize, Arc<PreparedGeometry>)>,
    cache_bytes: usize,
    epoch: usize,
}

/// Mean squared error of the normalised prediction over the rows of
/// weight 1 (`PreparedGeometry::weight`: the exposed points); 0 when
/// every row has weight 0.
pub fn mse(pred: &Tensor, target: &Tensor, weight: &Tensor) -> Result<Tensor> {
    let rows = weight.to_dtype(DType::F32)?.sum_all()?.to_scalar::<f32>()?;
    (pred - target)?
        .sqr()?
        .mul(weight)?
        .sum_all()?
        .affine(1.0 / f64::from(rows.max(1.0)), 0.0)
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
            cache: Default::default(),
            cache_bytes: 0,
            epoch: 0,
        })
    }

    fn draw_r0(&mut self) -> f32 {
        let (lo, hi) = self.options.r0_range;
        lo + (hi - lo) * self.rng.next_f32()
    }

    /// The geometry of object `key` for this epoch: the cached one while it
    /// is younger than `geometry_reuse` epochs, else a new r0 draw.
    fn geometry_for(&mut self, key: usize, rec: &ObjectRecord) -> Result<Arc<PreparedGeometry>> {
        let reuse = self.options.geometry_reuse.max(1);
        if let Some((built, g)) = self.cache.get(&key) {
            if self.epoch < built + reuse && self.epoch >= *built {
                return Ok(g.clone());
            }
        }
        let r0 = self.draw_r0();
        let g = Arc::new(prepare_geometry(
            &self.net.config,
            rec,
            r0,
            self.options.max_queries,
            self.params.dtype,
        )?);
        if reuse > 1 {
            if let Some((_, old)) = self.cache.remove(&key) {
                self.cache_bytes -= old.bytes();
            }
            if self.cache_bytes + g.bytes() <= self.options.geometry_cache_bytes {
                self.cache_bytes += g.bytes();
                self.cache.insert(key, (self.epoch, g.clone()));
            }
        }
        Ok(g)
    }

    /// One optimisation step on `rec`; returns the loss before the step.
    pub fn step(&mut self, rec: &ObjectRecord) -> Result<f32> {
        Ok(self.step_timed(usize::MAX, rec)?.loss)
    }

    /// One optimisation step on object `key` (its index in the training
    /// set: the geometry cache's key; `usize::MAX` caches nothing), with the
    /// wall time of each of its stages.
    pub fn step_timed(&mut self, key: usize, rec: &ObjectRecord) -> Result<StepTimes> {
        let t0 = Instant::now();
        let geometry = if key == usize::MAX {
            let r0 = self.draw_r0();
            Arc::new(prepare_geometry(
                &self.net.config,
                rec,
                r0,
                self.options.max_queries,
                self.params.dtype,
            )?)
        } else {
            self.geometry_for(key, rec)?
        };
        let rotation = self.rng.next_f32() * std::f32::consts::TAU;
        let p = geometry.rotated(rec, rotation, self.params.dtype)?;
        let t1 = Instant::now();
        let pred = self.net.forward(&p.x0, &p.q, &p.geometry, true)?;
        let loss = mse(&pred, &p.target, &p.weight)?;
        let t2 = Instant::now();
        let grads = loss.backward()?;
        let t3 = Instant::now();
        self.opt.step(&grads)?;
        self.steps += 1;
        let t4 = Instant::now();
        Ok(StepTimes {
            loss: loss.to_dtype(DType::F32)?.to_scalar::<f32>()?,
            queries: p.queries.len(),
            pairs: p.geometry.pair_count(),
            prepare: (t1 - t0).as_secs_f64(),
            forward: (t2 - t1).as_secs_f64(),
            backward: (t3 - t2).as_secs_f64(),
            update: (t4 - t3).as_secs_f64(),
        })
    }

    /// Bytes held by cached geometries.
    pub fn cache_bytes(&self) -> usize {
        self.cache_bytes
    }

    pub fn set_epoch(&mut self, epoch: usize) {
        self.epoch = epoch;
        let k = (epoch / self.options.decay_every.max(1)) as i32;
        self.opt
            .set_learning_rate(self.options.lr * self.options.lr_decay.powi(k));
    }

    /// Mean normalised MSE over `records` at a fixed r0 (inference mode).
    pub fn evaluate(&self, records: &[ObjectRecord], r0: f32) -> Result<f32> {
        self.evaluate_with(records, r0, false)
    }

    /// [`Trainer::evaluate`] with each object normalised by its own batch
    /// statistics (`batch_stats`: the forward in training mode, which also
    /// moves the running statistics; no weight changes): whether the error
    /// at an r0 is the running statistics' or the weights'.
    pub fn evaluate_with(
        &self,
        records: &[ObjectRecord],
        r0: f32,
        batch_stats: bool,
    ) -> Result<f32> {
        let mut total = 0.0;
        for rec in records {
            let p = self.unrotated(rec, r0)?;
            let pred = self.net.forward(&p.x0, &p.q, &p.geometry, batch_stats)?;
            total += mse(&pred, &p.target, &p.weight)?
                .to_dtype(DType::F32)?
                .to_scalar::<f32>()?;
        }
        Ok(total / records.len().max(1) as f32)
    }

    /// `rec`'s network inputs at `r0`, unrotated, at most `max_queries`.
    fn unrotated(&self, rec: &ObjectRecord, r0: f32) -> Result<Prepared> {
        let o = &self.options;
        prepare(
            &self.net.config,
            rec,
            r0,
            o.max_queries,
            0.0,
            self.params.dtype,
        )
    }

    /// Moves the batch-norm running statistics to `records` at `r0`:
    /// training-mode forwards (momentum `BN_MOMENTUM` each), no weight
    /// update. After a few dozen objects the statistics are those of r0.
    pub fn estimate_bn_at(&self, records: &[ObjectRecord], r0: f32) -> Result<()> {
        for rec in records {
            let p = self.unrotated(rec, r0)?;
            self.net.forward(&p.x0, &p.q, &p.geometry, true)?;
        }
        Ok(())
    }
}
