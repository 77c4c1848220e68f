//! Label-quality probe of the consensus filter, without learning: noisy bootstrap demonstrations
//! seed the memory, expert-driven episodes under feedback noise (executed) are filtered, and the
//! label metrics of `harness::labels` are printed — the quick way to calibrate the rule's
//! thresholds on seeds ≥ 1000 before any learning run.
//!
//! ```sh
//! cargo run --release -p harness --example label_probe -- --env lander --fb-sigma 0.3 --fb-p 1
//! ```
//!
//! `--ceiling` also prints the best any threshold on the residual to the rule's consensus could
//! do, chosen knowing which labels are corrupted, next to the same for a consensus free of context
//! bias (`scripts/consensus-ceiling.sh` tabulates it; docs/consensus.md, "The ceiling of the
//! consensus reference").
//!
//! Thresholds: the flags `--radius`, `--z`, `--noise-kappa`, … or `--set NAME=VALUE` with the
//! names of a run's `consensus.*` settings; both go through the project's one override engine.

mod args;
mod rollout;

use args::Args;
use clap::Parser;
use consistency_core::{
    estimate_label_noise, ConsensusRule, ConsistencyFilter, ContextEncoder, CosineMemory, Episode,
    FilterConfig, FilterStats, NoOracle, RequeryPolicy, ResidualTally, SegmentEncoder,
    SegmentMemory, Standardizer,
};
use harness::env::{make_env, make_expert, EnvKind};
use harness::labels::LabelTally;
use harness::noise::NoiseSpec;
use harness::run::{scale_transition, transition_rows};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rollout::{rollout, Recorded};

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let cfg = a.consensus()?;
    let rule = ConsensusRule::from_flat(cfg)?;
    let demo_noise = NoiseSpec {
        sigma: a.demo_sigma,
        p: 1.0,
    };
    let fb = NoiseSpec {
        sigma: a.fb_sigma,
        p: a.fb_p,
    };
    let mut tally = LabelTally::default();
    // Noise-aware mode: Σ‖a_t − c_t‖² against Σ V_t, per block, per episode and overall.
    let (mut block_rho, mut episode_rho, mut sum_g2, mut sum_v) =
        (Vec::<f64>::new(), Vec::<f64>::new(), 0f64, 0f64);
    let mut stats = FilterStats::default();
    let mut steps = ceiling::Ceiling::default();
    let mut temporal = ceiling::Ceiling::default();
    for seed in a.seed..a.seed + a.seeds {
        let mut env = make_env(a.env)?;
        let expert = make_expert(a.env)?;
        let (s_dim, a_dim, c_dim) = (env.policy_obs_dim(), env.act_dim(), env.context_dim());
        let l = a.segment_len.unwrap_or(match a.env {
            EnvKind::Panda => 5,
            _ => 8,
        });
        let mut rng = StdRng::seed_from_u64(seed);
        let demos: Vec<Recorded> = (0..a.demos)
            .map(|i| {
                rollout(
                    env.as_mut(),
                    expert.as_ref(),
                    seed * 1000 + i as u64,
                    &demo_noise,
                    false,
                    &mut rng,
                )
            })
            .collect::<anyhow::Result<_>>()?;
        if a.smoothness {
            let (mut n, mut jump, mut far) = (0usize, 0usize, 0usize);
            let delta = 0.1 * (a_dim as f32).sqrt();
            for d in &demos {
                let t = d.clean.len() / a_dim;
                for i in 2..t.saturating_sub(2) {
                    let row = |k: usize| &d.clean[k * a_dim..(k + 1) * a_dim];
                    let dist = |x: &[f32], y: &[f32]| {
                        x.iter()
                            .zip(y)
                            .map(|(p, q)| (p - q).powi(2))
                            .sum::<f32>()
                            .sqrt()
                    };
                    n += 1;
                    jump += usize::from(dist(row(i), row(i - 1)) > delta);
                    // Per-dimension median of the 4 temporal neighbours.
                    let med: Vec<f32> = (0..a_dim)
                        .map(|k| {
                            ceiling::median(&mut [
                                row(i - 2)[k],
                                row(i - 1)[k],
                                row(i + 1)[k],
                                row(i + 2)[k],
                            ])
                        })
                        .collect();
                    far += usize::from(dist(row(i), &med) > delta);
                }
            }
            println!(
                "seed {seed}: steps {n}, clean action moves > δ from the previous step: {:.3}, from the temporal median of t±1,2: {:.3}",
                jump as f64 / n as f64,
                far as f64 / n as f64
            );
            continue;
        }
        let transition = a.transition_gain != 0.0;
        // Context rows as the filter compares them: with `--transition-gain`, the harness's
        // transition-aware rows (scaled by the gain after standardisation).
        let rows = |r: &Recorded| -> Vec<f32> {
            if !transition {
                return r.contexts.clone();
            }
            let mut observed = r.contexts.clone();
            observed.extend_from_slice(&r.final_context);
            transition_rows(&observed, c_dim)
        };
        let gain_dims = |v: &mut [f32], width: usize| {
            if transition {
                scale_transition(v, width, a.transition_gain);
            }
        };
        let c_dim = if transition { 2 * c_dim } else { c_dim };
        let all: Vec<f32> = demos.iter().flat_map(&rows).collect();
        let scaler = Standardizer::fit(&all, c_dim)?;
        let labels: Vec<f32> = demos.iter().flat_map(|d| d.raw.clone()).collect();
        let mut standardised = Vec::new();
        scaler.apply_into(&all, &mut standardised)?;
        gain_dims(&mut standardised, c_dim);
        let map = metric::Map::fit(
            a.metric.as_deref(),
            a.metric_gain,
            &standardised,
            c_dim,
            &labels,
            a_dim,
        )?;
        let c_dim = map.out_dim();
        let encoder = ContextEncoder::new(c_dim, a.length_scale.unwrap_or((c_dim as f32).sqrt()))?;
        let requery = if a.drop_requery {
            RequeryPolicy::Drop
        } else {
            RequeryPolicy::Substitute
        };
        let filter_config = FilterConfig {
            segment_len: l,
            requery,
        };
        let mut filter = ConsistencyFilter::new(
            encoder.clone(),
            CosineMemory::new(encoder.dim())?,
            rule,
            filter_config,
        )?;
        let episode = |id: u64, r: &Recorded, expert: bool| -> anyhow::Result<Episode> {
            let t = r.raw.len() / a_dim;
            let mut std_ctx = Vec::with_capacity(r.contexts.len());
            scaler.apply_into(&rows(r), &mut std_ctx)?;
            gain_dims(&mut std_ctx, scaler.dim());
            let ctx = map.apply(&std_ctx);
            Ok(Episode::new(
                id,
                r.states.clone(),
                s_dim,
                r.raw.clone(),
                a_dim,
                vec![0.0; t],
                vec![expert; t],
            )?
            .with_contexts(ctx, c_dim)?)
        };
        for (i, d) in demos.iter().enumerate() {
            filter.seed_demo(&episode(i as u64, d, true)?)?;
        }
        if let Some(radius) = a.estimate_demo_var {
            let memory = filter.memory();
            let ids = memory.ids();
            let est = estimate_label_noise(ids.iter().filter_map(|&id| memory.get(id)), radius)?;
            eprintln!("seed {seed}: demo label variance estimate {est:?}");
            let mut c = *rule.flat();
            c.noise_demo_var = est.map_or(0.0, |e| e.var);
            filter = ConsistencyFilter::new(
                encoder.clone(),
                CosineMemory::new(encoder.dim())?,
                ConsensusRule::from_flat(c)?,
                filter_config,
            )?;
            for (i, d) in demos.iter().enumerate() {
                filter.seed_demo(&episode(i as u64, d, true)?)?;
            }
        }
        let mut run_tally = ResidualTally::default();
        for e in 0..a.episodes {
            let r = rollout(
                env.as_mut(),
                expert.as_ref(),
                seed * 1000 + 500 + e as u64,
                &fb,
                a.recorded,
                &mut rng,
            )?;
            let ep = episode(10_000 + e as u64, &r, true)?;
            if let (Some(gate), Some(ratio)) = (a.cumulative_gate, run_tally.ratio()) {
                let mut c = *filter.rule().flat();
                c.noise_gate = if ratio > f64::from(gate) {
                    a.open_gate
                } else {
                    f32::MAX
                };
                filter.rule_mut().set_config(c.into())?;
            }
            let out = filter.filter_episode(&ep, &mut NoOracle)?;
            for b in &out.blocks {
                if let Some(d) = &b.decision {
                    run_tally.observe(d.evidence());
                }
            }
            let (mut eg, mut ev) = (0f64, 0f64);
            for b in &out.blocks {
                let Some(d) = &b.decision else { continue };
                let e = d.evidence();
                let g: f64 = e.step_gaps.iter().map(|&x| f64::from(x).powi(2)).sum();
                let v: f64 = e.step_expected.iter().map(|&x| f64::from(x)).sum();
                if v > 0.0 {
                    block_rho.push(g / v);
                }
                eg += g;
                ev += v;
            }
            if ev > 0.0 {
                episode_rho.push(eg / ev);
            }
            sum_g2 += eg;
            sum_v += ev;
            let t = r.raw.len() / a_dim;
            let mut admitted: Vec<Option<&[f32]>> = vec![None; t];
            for s in &out.admitted {
                admitted[s.index] = Some(&s.action);
            }
            for (i, adm) in admitted.iter().enumerate() {
                let row = i * a_dim..(i + 1) * a_dim;
                tally.push(&r.raw[row.clone()], &r.clean[row], *adm);
            }
            if a.ceiling {
                ceiling::collect(
                    &out.blocks,
                    &r.raw,
                    &r.clean,
                    a_dim,
                    cfg.min_support,
                    &a.ceiling_keep_dims,
                    &mut steps,
                );
                if let Some(w) = a.ceiling_temporal {
                    ceiling::collect_temporal(&r.raw, &r.clean, a_dim, w, &mut temporal);
                }
            }
        }
        stats.add(&filter.stats());
    }
    if sum_v > 0.0 {
        let q = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
            format!("{:.2}/{:.2}/{:.2}", at(0.1), at(0.5), at(0.9))
        };
        eprintln!(
            "residual² / expected: overall {:.3}, blocks q10/50/90 {}, episodes {}",
            sum_g2 / sum_v,
            q(&mut block_rho),
            q(&mut episode_rho)
        );
    }
    if a.ceiling {
        println!(
            "{}",
            ceiling::report("rule's consensus", &mut steps, a.fb_p)
        );
        if let Some(w) = a.ceiling_temporal {
            println!(
                "{}",
                ceiling::report(
                    &format!("temporal median of t ± 1..{w}"),
                    &mut temporal,
                    a.fb_p
                )
            );
        }
        let (k, a_dim) = (cfg.k_steps, make_env(a.env)?.act_dim());
        let mut synthetic = ceiling::synthetic(a_dim, k, a.demo_sigma, a.fb_sigma, a.fb_p, a.seed);
        println!(
            "{}",
            ceiling::report(
                &format!("bias-free median of {k} demo-noise labels"),
                &mut synthetic,
                a.fb_p
            )
        );
    }
    let m = tally.metrics();
    let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
    println!(
        "env {} demo σ {} fb σ {} p {} | labels {} corrupted {} | precision {} recall {} recall_any {} | raw {} admitted {} ratio {} | clean altered {} admitted share {} | kept {} corrected {} requeried {} discarded {} passed {}",
        a.env,
        a.demo_sigma,
        a.fb_sigma,
        a.fb_p,
        m.online_labels_seen,
        m.corrupted,
        f(m.detection_precision),
        f(m.detection_recall),
        f(m.detection_recall_any),
        f(m.online_error_raw),
        f(m.online_error_admitted),
        f(m.online_error_admitted.zip(m.online_error_raw).map(|(x, y)| x / y)),
        f(m.clean_labels_altered),
        f(m.admitted_share),
        stats.kept,
        stats.corrected,
        stats.requeried,
        stats.discarded,
        stats.passed_through
    );
    Ok(())
}

/// The detection ceiling of a consensus ([`harness::labels::CeilingTally`], as every consensus run
/// records it), with what the probe adds: the per-dimension split of the reference error, the raw
/// error of the corrupted labels and the recall at ≤ 2% clean labels flagged.
mod ceiling {
    use consistency_core::BlockReport;
    use harness::labels::{label_noise, supported_consensus, CeilingTally};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    #[derive(Default)]
    pub struct Ceiling {
        tally: CeilingTally,
        /// |c_t − a*_t| per action dimension, over supported labels (sized by the first).
        gaps: Vec<Vec<f64>>,
        /// ‖a_t − a*_t‖ of the corrupted labels.
        corrupted_raw: Vec<f64>,
    }

    impl Ceiling {
        fn push(&mut self, raw: &[f32], clean: &[f32], consensus: Option<&[f32]>) {
            let (noise, corrupted) = label_noise(raw, clean);
            if corrupted {
                self.corrupted_raw.push(noise);
            }
            if let Some(c) = consensus {
                self.gaps.resize(self.gaps.len().max(c.len()), Vec::new());
                for ((g, &c), &a) in self.gaps.iter_mut().zip(c).zip(clean) {
                    g.push(f64::from(c - a).abs());
                }
            }
            self.tally.push(raw, clean, consensus);
        }
    }

    /// Every step of the episode: those of the filtered blocks with their consensus, the others
    /// unsupported; `keep_dims` take the label's own value in place of the consensus.
    pub fn collect(
        blocks: &[BlockReport],
        raw: &[f32],
        clean: &[f32],
        a_dim: usize,
        min_support: usize,
        keep_dims: &[usize],
        out: &mut Ceiling,
    ) {
        let consensus = supported_consensus(blocks, raw.len() / a_dim, a_dim, min_support);
        for (i, c) in consensus.into_iter().enumerate() {
            let row = i * a_dim..(i + 1) * a_dim;
            let (r, a) = (&raw[row.clone()], &clean[row]);
            let c = c.map(|mut c| {
                for &d in keep_dims {
                    if let (Some(v), Some(&own)) = (c.get_mut(d), r.get(d)) {
                        *v = own;
                    }
                }
                c
            });
            out.push(r, a, c.as_deref());
        }
    }

    /// Median of `v` (sorted in place; the mean of the two middle values for an even count).
    pub fn median(v: &mut [f32]) -> f32 {
        v.sort_by(f32::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        }
    }

    /// The candidate's own labels as reference: the per-dimension median of the labels at
    /// t ± 1..w (leave-one-out), unsupported with fewer than two of them.
    pub fn collect_temporal(raw: &[f32], clean: &[f32], a_dim: usize, w: usize, out: &mut Ceiling) {
        let t = raw.len() / a_dim;
        for i in 0..t {
            let nb: Vec<usize> = (i.saturating_sub(w)..(i + w + 1).min(t))
                .filter(|&j| j != i)
                .collect();
            let c = (nb.len() >= 2).then(|| {
                (0..a_dim)
                    .map(|k| {
                        let mut v: Vec<f32> = nb.iter().map(|&j| raw[j * a_dim + k]).collect();
                        median(&mut v)
                    })
                    .collect::<Vec<f32>>()
            });
            let row = i * a_dim..(i + 1) * a_dim;
            out.push(&raw[row.clone()], &clean[row], c.as_deref());
        }
    }

    /// Labels drawn as the probe's noise draws them, without clipping, against a consensus with no
    /// context bias: the per-dimension median of `k` copies of the clean action with demo noise.
    pub fn synthetic(a_dim: usize, k: usize, demo: f32, fb: f32, p: f32, seed: u64) -> Ceiling {
        let mut rng = StdRng::seed_from_u64(seed);
        let normal = move |rng: &mut StdRng| -> f32 { rng.sample(rand_distr::StandardNormal) };
        let zero = vec![0.0; a_dim];
        let mut out = Ceiling::default();
        for _ in 0..200_000 {
            let noisy = rng.random::<f32>() < p;
            let label: Vec<f32> = (0..a_dim)
                .map(|_| if noisy { fb * normal(&mut rng) } else { 0.0 })
                .collect();
            let cons: Vec<f32> = (0..a_dim)
                .map(|_| {
                    let mut v: Vec<f32> = (0..k).map(|_| demo * normal(&mut rng)).collect();
                    median(&mut v)
                })
                .collect();
            out.push(&label, &zero, Some(&cons));
        }
        out
    }

    fn quantile(v: &mut [f64], q: f64) -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    }

    /// The best a threshold on the residual can do, chosen knowing the truth: flag `r > τ` (and
    /// replace the flagged labels by the consensus) for every τ among the residuals.
    pub fn report(name: &str, c: &mut Ceiling, p: f32) -> String {
        let (labels, corrupted) = (c.tally.labels(), c.tally.corrupted());
        let Some(m) = c.tally.metrics() else {
            return format!("ceiling ({name}, p {p}): labels {labels}, no supported step");
        };
        let clean = labels - corrupted;
        let recall_at_clean2 = c
            .tally
            .sweep()
            .iter()
            .filter(|t| t.flagged_clean as f64 <= 0.02 * clean as f64)
            .map(|t| t.flagged_corrupted as f64 / corrupted.max(1) as f64)
            .fold(0.0, f64::max);
        // Each dimension's share of Σ‖c_t − a*_t‖², and its 90th percentile of |c_t − a*_t|.
        let total2: f64 = c.gaps.iter().flatten().map(|g| g * g).sum();
        let per_dim: Vec<String> = c
            .gaps
            .iter_mut()
            .map(|g| {
                let share = g.iter().map(|x| x * x).sum::<f64>() / total2.max(1e-12);
                format!("{:.3} ({:.0}%)", quantile(g, 0.9), 100.0 * share)
            })
            .collect();
        format!(
            "ceiling ({name}, p {p}): labels {labels} corrupted {corrupted} supported {:.3} | \
             reference error per dimension q90 (share of squares) {} | \
             reference error q50/q90 {:.3}/{:.3}, corrupted raw error q50 {:.3} | \
             best τ: recall at precision ≥ 0.9 {:.3}, precision at recall ≥ 0.8 {:.3}, \
             recall with ≤ 2% clean flagged {:.3} | admitted/raw best τ {:.3}, per-step oracle {:.3}",
            m.supported_share,
            per_dim.join(" / "),
            m.reference_error_q50,
            m.reference_error_q90,
            quantile(&mut c.corrupted_raw, 0.5),
            m.recall_at_precision_0_9,
            m.precision_at_recall_0_8,
            recall_at_clean2,
            m.admitted_ratio_best.unwrap_or(f64::NAN),
            m.admitted_ratio_oracle.unwrap_or(f64::NAN),
        )
    }
}

/// A context metric learned from the demos' (noisy) labels: per-dimension weights or an appended
/// linear prediction of the action.
mod metric {
    pub struct Map {
        kind: Kind,
        c_dim: usize,
        weights: Vec<f32>,
        /// Ridge coefficients, (C + 1) × A (the last row the intercept).
        coef: Vec<f64>,
        a_dim: usize,
        gain: f32,
    }

    #[derive(PartialEq)]
    enum Kind {
        Identity,
        Weights,
        Append,
    }

    impl Map {
        pub fn fit(
            kind: Option<&str>,
            gain: f32,
            x: &[f32],
            c_dim: usize,
            y: &[f32],
            a_dim: usize,
        ) -> anyhow::Result<Map> {
            let kind = match kind {
                None => Kind::Identity,
                Some("weights") => Kind::Weights,
                Some("append") => Kind::Append,
                Some(other) => anyhow::bail!("unknown --metric {other}: weights or append"),
            };
            // Ridge normal equations with an intercept: (XᵀX + λI) B = XᵀY.
            let p = c_dim + 1;
            let n = x.len() / c_dim;
            let (mut m, mut b) = (vec![0f64; p * p], vec![0f64; p * a_dim]);
            for i in 0..n {
                let row: Vec<f64> = x[i * c_dim..(i + 1) * c_dim]
                    .iter()
                    .map(|&v| f64::from(v))
                    .chain(std::iter::once(1.0))
                    .collect();
                for r in 0..p {
                    for c in 0..p {
                        m[r * p + c] += row[r] * row[c];
                    }
                    for k in 0..a_dim {
                        b[r * a_dim + k] += row[r] * f64::from(y[i * a_dim + k]);
                    }
                }
            }
            for r in 0..c_dim {
                m[r * p + r] += 1e-3 * n as f64;
            }
            let coef = nalgebra::DMatrix::from_row_slice(p, p, &m)
                .cholesky()
                .map(|ch| ch.solve(&nalgebra::DMatrix::from_row_slice(p, a_dim, &b)))
                .ok_or_else(|| anyhow::anyhow!("the ridge system is not positive definite"))?;
            // Row-major (C + 1) × A, as `apply` reads it.
            let coef: Vec<f64> = coef.transpose().iter().copied().collect();
            let mut weights: Vec<f32> = (0..c_dim)
                .map(|d| {
                    (0..a_dim)
                        .map(|k| coef[d * a_dim + k].powi(2))
                        .sum::<f64>()
                        .sqrt() as f32
                })
                .collect();
            let rms = (weights.iter().map(|w| w * w).sum::<f32>() / c_dim as f32).sqrt();
            for w in &mut weights {
                *w /= rms.max(1e-12);
            }
            eprintln!("metric weights {weights:.2?}");
            Ok(Map {
                kind,
                c_dim,
                weights,
                coef,
                a_dim,
                gain,
            })
        }

        pub fn out_dim(&self) -> usize {
            match self.kind {
                Kind::Append => self.c_dim + self.a_dim,
                _ => self.c_dim,
            }
        }

        pub fn apply(&self, x: &[f32]) -> Vec<f32> {
            let mut out = Vec::with_capacity(x.len() / self.c_dim * self.out_dim());
            for row in x.chunks_exact(self.c_dim) {
                match self.kind {
                    Kind::Identity => out.extend_from_slice(row),
                    Kind::Weights => out.extend(row.iter().zip(&self.weights).map(|(v, w)| v * w)),
                    Kind::Append => {
                        out.extend_from_slice(row);
                        for k in 0..self.a_dim {
                            let mut v = self.coef[self.c_dim * self.a_dim + k];
                            for (d, &xd) in row.iter().enumerate() {
                                v += self.coef[d * self.a_dim + k] * f64::from(xd);
                            }
                            out.push(self.gain * v as f32);
                        }
                    }
                }
            }
            out
        }
    }
}
