//! Seeded weight initialisation into a [`VarMap`].

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::rngs::StdRng;
use rand::Rng;

/// Creates a variable of `dims` with values U(−bound, bound) drawn from `rng`, registers it in
/// `varmap` under `name` and returns it.
pub(crate) fn uniform(
    varmap: &VarMap,
    name: &str,
    dims: &[usize],
    bound: f32,
    rng: &mut StdRng,
) -> candle_core::Result<Var> {
    let n: usize = dims.iter().product();
    let data: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..=bound)).collect();
    insert(varmap, name, Tensor::from_vec(data, dims, &Device::Cpu)?)
}

/// Registers a constant tensor (e.g. normalisation statistics) as a variable.
pub(crate) fn insert(varmap: &VarMap, name: &str, tensor: Tensor) -> candle_core::Result<Var> {
    let var = Var::from_tensor(&tensor.to_dtype(DType::F32)?)?;
    varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("var map lock poisoned".into()))?
        .insert(name.to_string(), var.clone());
    Ok(var)
}

/// PyTorch's default bound for a linear layer with `fan_in` inputs: 1/√fan_in.
pub(crate) fn linear_bound(fan_in: usize) -> f32 {
    1.0 / (fan_in.max(1) as f32).sqrt()
}

/// Reads a named variable from a var map.
pub(crate) fn get(varmap: &VarMap, name: &str) -> candle_core::Result<Var> {
    varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("var map lock poisoned".into()))?
        .get(name)
        .cloned()
        .ok_or_else(|| candle_core::Error::Msg(format!("missing variable {name}")))
}
