//! The segment encoder: an LSTM over `[s_t, a_t]` with a linear projection to an L2-normalised
//! embedding, pre-trained with a supervised contrastive loss on bootstrap segments labelled by the
//! expert's phase.

use super::adam::Adam;
use super::init;
use super::kernels;
use super::{ModelError, Result};
use candle_core::{Device, Tensor, Var};
use candle_nn::rnn::LSTMState;
use candle_nn::{VarBuilder, VarMap};
use consistency_core::{Segment, SegmentEncoder};
use rand::rngs::StdRng;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Architecture and pre-training settings of the encoder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmEncoderConfig {
    /// LSTM hidden size.
    pub hidden: usize,
    /// Embedding dimension.
    pub embed_dim: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Supervised-contrastive temperature.
    pub temperature: f32,
    /// Segments per pre-training batch.
    pub batch: usize,
}

impl std::fmt::Debug for LstmEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LstmEncoder")
            .field("state_dim", &self.state_dim)
            .field("action_dim", &self.action_dim)
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Default for LstmEncoderConfig {
    fn default() -> Self {
        LstmEncoderConfig {
            hidden: 64,
            embed_dim: 32,
            lr: 3e-3,
            temperature: 1.0,
            batch: 64,
        }
    }
}

/// Whether an embedding is for inference or for pre-training (which needs the gradients).
#[derive(Debug, Clone, Copy)]
enum Pass {
    Infer,
    Train,
}

/// LSTM segment encoder. Inputs are standardised per feature with statistics fitted on the
/// pre-training segments (stored with the weights). Implements [`SegmentEncoder`].
pub struct LstmEncoder {
    config: LstmEncoderConfig,
    varmap: VarMap,
    /// The LSTM's input and recurrent weights `[4H, S+A]`, `[4H, H]` and biases `[4H]` (gates in
    /// the order input, forget, cell, output), under candle-nn's names (`lstm.weight_ih_l0`, ...).
    w_ih: Var,
    w_hh: Var,
    b_ih: Var,
    b_hh: Var,
    proj_w: Var,
    proj_b: Var,
    mean: Var,
    std: Var,
    state_dim: usize,
    action_dim: usize,
}

impl LstmEncoder {
    /// Fresh encoder for segments with `state_dim`-long states and `action_dim`-long actions, weights
    /// drawn from `rng` (PyTorch's U(±1/√hidden) for the LSTM, U(±1/√fan_in) for the projection).
    pub fn new(
        state_dim: usize,
        action_dim: usize,
        config: LstmEncoderConfig,
        rng: &mut StdRng,
    ) -> Result<Self> {
        if config.hidden == 0
            || config.embed_dim == 0
            || config.batch < 2
            || state_dim + action_dim == 0
        {
            return Err(ModelError::Config(format!(
                "encoder needs non-zero sizes and batch >= 2, got {config:?}"
            )));
        }
        if !(config.temperature.is_finite() && config.temperature > 0.0) {
            return Err(ModelError::Config(format!(
                "temperature must be > 0, got {}",
                config.temperature
            )));
        }
        let varmap = VarMap::new();
        let input = state_dim + action_dim;
        let h = config.hidden;
        let kb = init::linear_bound(h);
        init::uniform(&varmap, "lstm.weight_ih_l0", &[4 * h, input], kb, rng)?;
        init::uniform(&varmap, "lstm.weight_hh_l0", &[4 * h, h], kb, rng)?;
        init::uniform(&varmap, "lstm.bias_ih_l0", &[4 * h], kb, rng)?;
        init::uniform(&varmap, "lstm.bias_hh_l0", &[4 * h], kb, rng)?;
        init::uniform(
            &varmap,
            "proj.weight",
            &[h, config.embed_dim],
            init::linear_bound(h),
            rng,
        )?;
        init::uniform(
            &varmap,
            "proj.bias",
            &[config.embed_dim],
            init::linear_bound(h),
            rng,
        )?;
        init::insert(
            &varmap,
            "norm.mean",
            Tensor::zeros(input, candle_core::DType::F32, &Device::Cpu)?,
        )?;
        init::insert(
            &varmap,
            "norm.std",
            Tensor::ones(input, candle_core::DType::F32, &Device::Cpu)?,
        )?;
        Self::assemble(varmap, config, state_dim, action_dim)
    }

    fn assemble(
        varmap: VarMap,
        config: LstmEncoderConfig,
        state_dim: usize,
        action_dim: usize,
    ) -> Result<Self> {
        // candle-nn's LSTM layer checks the shapes of the four weights under its names.
        let vb = VarBuilder::from_varmap(&varmap, candle_core::DType::F32, &Device::Cpu);
        candle_nn::rnn::lstm(
            state_dim + action_dim,
            config.hidden,
            candle_nn::rnn::LSTMConfig::default(),
            vb.pp("lstm"),
        )?;
        Ok(LstmEncoder {
            w_ih: init::get(&varmap, "lstm.weight_ih_l0")?,
            w_hh: init::get(&varmap, "lstm.weight_hh_l0")?,
            b_ih: init::get(&varmap, "lstm.bias_ih_l0")?,
            b_hh: init::get(&varmap, "lstm.bias_hh_l0")?,
            proj_w: init::get(&varmap, "proj.weight")?,
            proj_b: init::get(&varmap, "proj.bias")?,
            mean: init::get(&varmap, "norm.mean")?,
            std: init::get(&varmap, "norm.std")?,
            varmap,
            config,
            state_dim,
            action_dim,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LstmEncoderConfig {
        &self.config
    }

    fn check(&self, segment: &Segment) -> Result<()> {
        if segment.state_dim() != self.state_dim || segment.action_dim() != self.action_dim {
            return Err(ModelError::Dim {
                what: "segment state+action width",
                expected: self.state_dim + self.action_dim,
                got: segment.state_dim() + segment.action_dim(),
            });
        }
        Ok(())
    }

    /// Stacks equally long segments into per-step inputs `[B, S+A]` (raw, unnormalised).
    fn steps(&self, segments: &[&Segment]) -> Result<Vec<Tensor>> {
        let len = segments[0].len();
        let width = self.state_dim + self.action_dim;
        let mut out = Vec::with_capacity(len);
        for t in 0..len {
            let mut rows = Vec::with_capacity(segments.len() * width);
            for s in segments {
                rows.extend_from_slice(s.state(t));
                rows.extend_from_slice(s.action(t));
            }
            out.push(Tensor::from_vec(
                rows,
                (segments.len(), width),
                &Device::Cpu,
            )?);
        }
        Ok(out)
    }

    /// Embeds equally long segments: `[B, embed_dim]`, rows of unit L2 norm (`pass`: see
    /// [`LstmEncoder::step`]).
    fn embed(&self, segments: &[&Segment], pass: Pass) -> Result<Tensor> {
        let steps = self.steps(segments)?;
        let zeros = Tensor::zeros(
            (segments.len(), self.config.hidden),
            candle_core::DType::F32,
            &Device::Cpu,
        )?;
        let mut state = LSTMState {
            h: zeros.clone(),
            c: zeros,
        };
        for x in steps {
            let x = x
                .broadcast_sub(self.mean.as_tensor())?
                .broadcast_div(self.std.as_tensor())?;
            state = self.step(&x, &state, pass)?;
        }
        let z = state
            .h()
            .matmul(self.proj_w.as_tensor())?
            .broadcast_add(self.proj_b.as_tensor())?;
        let norm = (z.sqr()?.sum_keepdim(1)? + 1e-12)?.sqrt()?;
        Ok(z.broadcast_div(&norm)?)
    }

    /// One LSTM step: candle-nn's `LSTM::step` operation for operation, except that for
    /// inference the two products by the weights go through [`kernels::matmul_by_transposed`],
    /// which keeps a small batch (one segment) from gemm's width-dependent horizontal kernels, so
    /// an embedding is the same bits with the `avx512` feature on an AVX-512 CPU as on AVX2.
    /// Pre-training keeps Candle's products, which carry the gradients (with the default sizes,
    /// batch 64 × 4 gates × hidden 64, they never reach the horizontal kernels).
    fn step(&self, x: &Tensor, state: &LSTMState, pass: Pass) -> Result<LSTMState> {
        let product = |x: &Tensor, w: &Var| match pass {
            Pass::Infer => kernels::matmul_by_transposed(x, w.as_tensor()),
            Pass::Train => x.matmul(&w.as_tensor().t()?),
        };
        let w_ih = product(x, &self.w_ih)?.broadcast_add(self.b_ih.as_tensor())?;
        let w_hh = product(&state.h, &self.w_hh)?.broadcast_add(self.b_hh.as_tensor())?;
        let chunks = (&w_ih + &w_hh)?.chunk(4, 1)?;
        let in_gate = candle_nn::ops::sigmoid(&chunks[0])?;
        let forget_gate = candle_nn::ops::sigmoid(&chunks[1])?;
        let cell_gate = chunks[2].tanh()?;
        let out_gate = candle_nn::ops::sigmoid(&chunks[3])?;
        let c = ((forget_gate * &state.c)? + (in_gate * cell_gate)?)?;
        let h = (out_gate * c.tanh()?)?;
        Ok(LSTMState { h, c })
    }

    /// Sets the input standardisation from the per-feature mean and standard deviation of every step
    /// of `segments` (constant features get σ = 1).
    pub fn fit_normalisation(&mut self, segments: &[Segment]) -> Result<()> {
        let width = self.state_dim + self.action_dim;
        let mut sum = vec![0f64; width];
        let mut sq = vec![0f64; width];
        let mut n = 0usize;
        for s in segments {
            self.check(s)?;
            for t in 0..s.len() {
                for (j, v) in s.state(t).iter().chain(s.action(t)).enumerate() {
                    sum[j] += *v as f64;
                    sq[j] += (*v as f64).powi(2);
                }
                n += 1;
            }
        }
        if n == 0 {
            return Err(ModelError::Empty("encoder normalisation"));
        }
        let mean: Vec<f32> = sum.iter().map(|s| (s / n as f64) as f32).collect();
        let std: Vec<f32> = sq
            .iter()
            .zip(&sum)
            .map(|(q, s)| {
                let m = s / n as f64;
                let sd = (q / n as f64 - m * m).max(0.0).sqrt() as f32;
                if sd < 1e-4 {
                    1.0
                } else {
                    sd
                }
            })
            .collect();
        self.mean
            .set(&Tensor::from_vec(mean, width, &Device::Cpu)?)?;
        self.std.set(&Tensor::from_vec(std, width, &Device::Cpu)?)?;
        Ok(())
    }

    /// Supervised contrastive loss (Khosla et al. 2020) of equally long `segments` with class
    /// `labels`: for each anchor with at least one positive, minus the mean over its positives of
    /// log softmax of cosine similarity / temperature over all other segments.
    pub fn contrastive_loss(&self, segments: &[&Segment], labels: &[usize]) -> Result<Tensor> {
        let n = segments.len();
        if n < 2 || labels.len() != n {
            return Err(ModelError::Dim {
                what: "contrastive batch labels",
                expected: n.max(2),
                got: labels.len(),
            });
        }
        for s in segments {
            self.check(s)?;
            if s.len() != segments[0].len() {
                return Err(ModelError::Dim {
                    what: "contrastive batch segment length",
                    expected: segments[0].len(),
                    got: s.len(),
                });
            }
        }
        let z = self.embed(segments, Pass::Train)?;
        let sim = z
            .matmul(&z.t()?)?
            .affine(1.0 / self.config.temperature as f64, 0.0)?;
        let mut self_mask = vec![0f32; n * n];
        let mut pos = vec![0f32; n * n];
        let mut anchors = 0usize;
        for i in 0..n {
            self_mask[i * n + i] = -1e9;
            let count = (0..n).filter(|&j| j != i && labels[j] == labels[i]).count();
            if count > 0 {
                anchors += 1;
                for j in 0..n {
                    if j != i && labels[j] == labels[i] {
                        pos[i * n + j] = 1.0 / count as f32;
                    }
                }
            }
        }
        if anchors == 0 {
            return Err(ModelError::Empty(
                "contrastive batch without positive pairs",
            ));
        }
        let logits = sim.broadcast_add(&Tensor::from_vec(self_mask, (n, n), &Device::Cpu)?)?;
        let log_prob = candle_nn::ops::log_softmax(&logits, 1)?;
        let pos = Tensor::from_vec(pos, (n, n), &Device::Cpu)?;
        Ok((log_prob * pos)?
            .sum_all()?
            .affine(-1.0 / anchors as f64, 0.0)?)
    }

    /// Pre-trains on equally long `segments` with phase `labels` for `steps` Adam steps. Batches are
    /// class-balanced: each element picks a label uniformly among those present, then a segment of
    /// that label. Fits the input normalisation first. Returns the loss of every step.
    pub fn pretrain(
        &mut self,
        segments: &[Segment],
        labels: &[usize],
        steps: usize,
        rng: &mut StdRng,
    ) -> Result<Vec<f32>> {
        if segments.len() < 2 {
            return Err(ModelError::Empty("encoder pre-training"));
        }
        if labels.len() != segments.len() {
            return Err(ModelError::Dim {
                what: "pre-training labels",
                expected: segments.len(),
                got: labels.len(),
            });
        }
        self.fit_normalisation(segments)?;
        let mut classes: Vec<usize> = labels.to_vec();
        classes.sort_unstable();
        classes.dedup();
        let by_class: Vec<Vec<usize>> = classes
            .iter()
            .map(|c| (0..labels.len()).filter(|&i| labels[i] == *c).collect())
            .collect();
        let mut vars = self.lstm_vars();
        vars.push(self.proj_w.clone());
        vars.push(self.proj_b.clone());
        let mut opt = Adam::new(vars, self.config.lr);
        let mut losses = Vec::with_capacity(steps);
        for _ in 0..steps {
            let mut batch = Vec::with_capacity(self.config.batch);
            let mut batch_labels = Vec::with_capacity(self.config.batch);
            for _ in 0..self.config.batch {
                let c = rng.random_range(0..classes.len());
                let i = by_class[c][rng.random_range(0..by_class[c].len())];
                batch.push(&segments[i]);
                batch_labels.push(labels[i]);
            }
            let loss = match self.contrastive_loss(&batch, &batch_labels) {
                Ok(l) => l,
                Err(ModelError::Empty(_)) => continue,
                Err(e) => return Err(e),
            };
            opt.backward_step(&loss)?;
            losses.push(loss.to_scalar::<f32>()?);
        }
        Ok(losses)
    }

    fn lstm_vars(&self) -> Vec<Var> {
        vec![
            self.w_ih.clone(),
            self.w_hh.clone(),
            self.b_ih.clone(),
            self.b_hh.clone(),
        ]
    }

    /// Saves weights and normalisation statistics as safetensors.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        self.varmap.save(path)?;
        Ok(())
    }

    /// Loads weights saved by [`LstmEncoder::save`] into this (same-shaped) encoder.
    pub fn load(&mut self, path: impl AsRef<Path>) -> Result<()> {
        self.varmap.load(path)?;
        let varmap = std::mem::replace(&mut self.varmap, VarMap::new());
        *self = Self::assemble(varmap, self.config, self.state_dim, self.action_dim)?;
        Ok(())
    }

    /// Mean cosine similarity between embeddings of same-label pairs and of different-label pairs.
    pub fn similarity_by_label(
        &self,
        segments: &[Segment],
        labels: &[usize],
    ) -> Result<(f32, f32)> {
        let z = self
            .encode_batch(segments)
            .map_err(|e| ModelError::Config(e.to_string()))?;
        let (mut same, mut ns, mut cross, mut nc) = (0f64, 0usize, 0f64, 0usize);
        for i in 0..z.len() {
            for j in (i + 1)..z.len() {
                let c: f32 = z[i].iter().zip(&z[j]).map(|(a, b)| a * b).sum();
                if labels[i] == labels[j] {
                    same += c as f64;
                    ns += 1;
                } else {
                    cross += c as f64;
                    nc += 1;
                }
            }
        }
        Ok((
            (same / ns.max(1) as f64) as f32,
            (cross / nc.max(1) as f64) as f32,
        ))
    }
}

impl SegmentEncoder for LstmEncoder {
    fn dim(&self) -> usize {
        self.config.embed_dim
    }

    fn encode(&self, segment: &Segment) -> consistency_core::Result<Vec<f32>> {
        self.check(segment)
            .map_err(consistency_core::Error::encoder)?;
        let z = self
            .embed(&[segment], Pass::Infer)
            .map_err(consistency_core::Error::encoder)?;
        z.flatten_all()
            .and_then(|t| t.to_vec1())
            .map_err(consistency_core::Error::encoder)
    }

    fn encode_batch(&self, segments: &[Segment]) -> consistency_core::Result<Vec<Vec<f32>>> {
        let mut out = vec![Vec::new(); segments.len()];
        // Group equally long segments so each group runs as one batch.
        let mut lens: Vec<usize> = segments.iter().map(|s| s.len()).collect();
        lens.sort_unstable();
        lens.dedup();
        for len in lens {
            let idx: Vec<usize> = (0..segments.len())
                .filter(|&i| segments[i].len() == len)
                .collect();
            let group: Vec<&Segment> = idx.iter().map(|&i| &segments[i]).collect();
            for s in &group {
                self.check(s).map_err(consistency_core::Error::encoder)?;
            }
            let z = self
                .embed(&group, Pass::Infer)
                .map_err(consistency_core::Error::encoder)?;
            let rows: Vec<Vec<f32>> = z.to_vec2().map_err(consistency_core::Error::encoder)?;
            for (i, row) in idx.into_iter().zip(rows) {
                out[i] = row;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_nn::rnn::RNN;
    use consistency_core::Origin;
    use rand::SeedableRng;

    fn segments(n: usize, len: usize, s: usize, a: usize, rng: &mut StdRng) -> Vec<Segment> {
        (0..n)
            .map(|_| {
                let states = (0..len * s).map(|_| rng.random_range(-2.0..2.0)).collect();
                let actions = (0..len * a).map(|_| rng.random_range(-1.0..1.0)).collect();
                Segment::new(states, s, actions, a, vec![0.0; len], Origin::default()).unwrap()
            })
            .collect()
    }

    /// What the encoder computed with candle-nn's LSTM layer before it had its own step.
    fn candle_nn_embedding(enc: &LstmEncoder, segs: &[&Segment]) -> Vec<u32> {
        let vb = VarBuilder::from_varmap(&enc.varmap, candle_core::DType::F32, &Device::Cpu);
        let lstm = candle_nn::rnn::lstm(
            enc.state_dim + enc.action_dim,
            enc.config.hidden,
            candle_nn::rnn::LSTMConfig::default(),
            vb.pp("lstm"),
        )
        .unwrap();
        let mut state = lstm.zero_state(segs.len()).unwrap();
        for x in enc.steps(segs).unwrap() {
            let x = x
                .broadcast_sub(enc.mean.as_tensor())
                .unwrap()
                .broadcast_div(enc.std.as_tensor())
                .unwrap();
            state = lstm.step(&x, &state).unwrap();
        }
        let z = state
            .h()
            .matmul(enc.proj_w.as_tensor())
            .unwrap()
            .broadcast_add(enc.proj_b.as_tensor())
            .unwrap();
        let norm = (z.sqr().unwrap().sum_keepdim(1).unwrap() + 1e-12)
            .unwrap()
            .sqrt()
            .unwrap();
        let z = z.broadcast_div(&norm).unwrap();
        let v: Vec<f32> = z.flatten_all().unwrap().to_vec1().unwrap();
        v.into_iter().map(f32::to_bits).collect()
    }

    #[test]
    fn embeddings_equal_candle_nn_lstm_bit_for_bit_where_gemm_runs_avx2() {
        let mut rng = StdRng::seed_from_u64(3);
        // The lander's and Panda's policy inputs.
        for (s, a) in [(8, 2), (22, 4)] {
            let mut enc = LstmEncoder::new(s, a, LstmEncoderConfig::default(), &mut rng).unwrap();
            let segs = segments(5, 8, s, a, &mut rng);
            enc.fit_normalisation(&segs).unwrap();
            // One segment at a time (the filter's case, the small products) and a batch.
            for batch in [&segs[..1], &segs[1..2], &segs[..]] {
                let refs: Vec<&Segment> = batch.iter().collect();
                let got: Vec<u32> = enc
                    .embed(&refs, Pass::Infer)
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap()
                    .into_iter()
                    .map(f32::to_bits)
                    .collect();
                let want = candle_nn_embedding(&enc, &refs);
                assert_eq!(got.len(), want.len());
                if crate::provenance::avx512_kernels() && refs.len() == 1 {
                    // Candle's own small products reduce 16 lanes wide here; ours do not.
                    continue;
                }
                assert_eq!(got, want, "state {s}, action {a}, batch {}", refs.len());
            }
        }
    }

    #[test]
    fn pretraining_a_small_encoder_trains_the_lstm() {
        // Batch 4 × 4 gates × hidden 8 = 128 outputs per product, below the horizontal-kernel
        // bound: pre-training must still use the products that carry gradients. (With a batch of
        // 2 the contrastive loss is constant: each anchor's only other segment is its positive.)
        let mut rng = StdRng::seed_from_u64(4);
        let config = LstmEncoderConfig {
            hidden: 8,
            embed_dim: 4,
            batch: 4,
            ..LstmEncoderConfig::default()
        };
        let mut enc = LstmEncoder::new(3, 1, config, &mut rng).unwrap();
        let segs = segments(6, 4, 3, 1, &mut rng);
        let labels = [0, 0, 0, 1, 1, 1];
        let before: Vec<Vec<f32>> = enc
            .lstm_vars()
            .iter()
            .map(|v| v.as_tensor().flatten_all().unwrap().to_vec1().unwrap())
            .collect();
        let losses = enc.pretrain(&segs, &labels, 5, &mut rng).unwrap();
        assert!(!losses.is_empty());
        for (v, b) in enc.lstm_vars().iter().zip(&before) {
            let after: Vec<f32> = v.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
            assert_ne!(&after, b, "an LSTM weight did not move in pre-training");
        }
    }
}
