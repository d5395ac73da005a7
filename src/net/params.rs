//! Named, trainable parameters in a fixed creation order, initialised
//! deterministically from a seed; saved and loaded by name.

use crate::util::rng::Pcg32;
use candle_core::{DType, Device, Result, Shape, Tensor, Var};

pub struct Params {
    pub dtype: DType,
    pub device: Device,
    vars: Vec<(String, Var)>,
    rng: Pcg32,
}

impl Params {
    pub fn new(dtype: DType, seed: u64) -> Params {
        Params {
            dtype,
            device: Device::Cpu,
            vars: Vec::new(),
            rng: Pcg32::new(seed, 0x9a7a),
        }
    }

    fn add(&mut self, name: &str, values: Vec<f64>, shape: Shape) -> Result<Tensor> {
        assert!(
            self.vars.iter().all(|(n, _)| n != name),
            "duplicate parameter {name}"
        );
        let t = Tensor::from_vec(values, shape, &self.device)?.to_dtype(self.dtype)?;
        let var = Var::from_tensor(&t)?;
        let out = var.as_tensor().clone();
        self.vars.push((name.to_string(), var));
        Ok(out)
    }

    /// Uniform in +-sqrt(6 / fan_in) (He/Kaiming uniform for ReLU-like nets).
    pub fn uniform<S: Into<Shape>>(
        &mut self,
        name: &str,
        shape: S,
        fan_in: usize,
    ) -> Result<Tensor> {
        let shape = shape.into();
        let bound = (6.0 / fan_in.max(1) as f64).sqrt();
        let values = (0..shape.elem_count())
            .map(|_| (self.rng.next_f64() * 2.0 - 1.0) * bound)
            .collect();
        self.add(name, values, shape)
    }

    pub fn constant<S: Into<Shape>>(&mut self, name: &str, shape: S, value: f64) -> Result<Tensor> {
        let shape = shape.into();
        self.add(name, vec![value; shape.elem_count()], shape)
    }

    pub fn vars(&self) -> Vec<Var> {
        self.vars.iter().map(|(_, v)| v.clone()).collect()
    }

    pub fn named(&self) -> impl Iterator<Item = (&str, &Var)> {
        self.vars.iter().map(|(n, v)| (n.as_str(), v))
    }

    pub fn get(&self, name: &str) -> Option<&Var> {
        self.vars.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    pub fn count(&self) -> usize {
        self.vars
            .iter()
            .map(|(_, v)| v.as_tensor().elem_count())
            .sum()
    }
}
