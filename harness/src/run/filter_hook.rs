//! The filter hook: which expert labels of a finished episode reach the human buffer.
//!
//! [`LabelGate::AdmitAll`] admits every expert step as labelled (BC's demos, ThriftyDAgger). The
//! consistency methods cut every takeover into segments of L steps (the last one takes the remainder,
//! so L ≤ length < 2L; shorter takeovers stay whole and pass through) and send each segment through
//! [`consistency_core::ConsistencyFilter::filter_episode`] as one candidate (paper §3). A requery
//! asks the caller's `relabel` function for fresh (noisy) labels.

use super::rollout::Rollout;
use super::seeds::{rng, stream};
use super::settings::Settings;
use super::{FilterKind, RunConfig, RunError};
use crate::env::Expert;
use crate::models::LstmEncoder;
use consistency_core::{
    AdmissionRule, AdmittedStep, ConsistencyFilter, ConsistencyRule, CosineMemory, FilterConfig,
    FilterStats, RequeryOracle, RequeryPolicy, Segment, SegmentEncoder, SimilarityGate, Source,
};

type Filter = ConsistencyFilter<LstmEncoder, CosineMemory, Box<dyn AdmissionRule>>;

/// The gate in front of the human buffer.
pub(crate) enum LabelGate {
    /// Every expert label is admitted unchanged.
    AdmitAll,
    /// Every takeover segment goes through the consistency filter.
    Filter(Box<Filter>),
}

/// The expert labels of one episode that reach the human buffer, with the filter's counts.
#[derive(Debug, Default)]
pub(crate) struct Admitted {
    /// Admitted steps in episode order (indices into the episode).
    pub(crate) steps: Vec<AdmittedStep>,
    /// The filter's counts for this episode (zero for [`LabelGate::AdmitAll`]).
    pub(crate) stats: FilterStats,
}

/// The contrastive loss of the encoder's first and last pre-training steps.
pub(crate) type EncoderLoss = Option<(f32, f32)>;

impl LabelGate {
    /// The gate of `config.method`. A filtering method pre-trains the segment encoder on phase-labelled
    /// windows of the bootstrap `demos` and seeds the filter's memory with every demo.
    pub(crate) fn build(
        config: &RunConfig,
        settings: &Settings,
        demos: &[Rollout],
        expert: &dyn Expert,
        (s_dim, a_dim): (usize, usize),
    ) -> Result<(LabelGate, EncoderLoss), RunError> {
        let Some(kind) = config.method.filter() else {
            return Ok((LabelGate::AdmitAll, None));
        };
        let mut enc_rng = rng(config.seed, stream::ENCODER, 0);
        let mut encoder = LstmEncoder::new(s_dim, a_dim, settings.encoder, &mut enc_rng)?;
        let (segs, labels) = phase_segments(demos, expert, settings.segment_len, s_dim, a_dim)?;
        let mut encoder_loss = None;
        if segs.len() >= 2 {
            let losses = encoder.pretrain(&segs, &labels, settings.encoder_steps, &mut enc_rng)?;
            encoder_loss = Some((
                losses.first().copied().unwrap_or(0.0),
                losses.last().copied().unwrap_or(0.0),
            ));
        }
        let (rule, requery): (Box<dyn AdmissionRule>, RequeryPolicy) = match kind {
            FilterKind::Similarity => (
                Box::new(SimilarityGate::new(settings.rule.tau_sim)?),
                RequeryPolicy::Drop,
            ),
            FilterKind::Consistency { requery } => (
                Box::new(ConsistencyRule::new(settings.rule)?),
                if requery {
                    config.requery
                } else {
                    RequeryPolicy::Drop
                },
            ),
        };
        let dim = encoder.dim();
        let mut f = ConsistencyFilter::new(
            encoder,
            CosineMemory::new(dim)?,
            rule,
            FilterConfig {
                segment_len: settings.segment_len,
                requery,
            },
        )?;
        for (i, d) in demos.iter().enumerate() {
            f.seed_demo(&d.episode(i as u64, s_dim, a_dim)?)?;
        }
        Ok((LabelGate::Filter(Box::new(f)), encoder_loss))
    }

    /// The admitted labels of episode `r` (core id `episode_id`). `relabel(t)` gives a fresh label
    /// for step `t` when a segment is requeried with [`RequeryPolicy::AskExpert`]; its first error
    /// ends the call.
    pub(crate) fn admit(
        &mut self,
        r: &Rollout,
        episode_id: u64,
        segment_len: usize,
        (s_dim, a_dim): (usize, usize),
        relabel: &mut dyn FnMut(usize) -> Result<Vec<f32>, RunError>,
    ) -> Result<Admitted, RunError> {
        let mut out = Admitted::default();
        let f = match self {
            LabelGate::AdmitAll => {
                out.steps = (0..r.len())
                    .filter(|&t| r.expert[t])
                    .map(|t| AdmittedStep {
                        index: t,
                        action: r.actions[t * a_dim..(t + 1) * a_dim].to_vec(),
                        changed: false,
                    })
                    .collect();
                return Ok(out);
            }
            LabelGate::Filter(f) => f,
        };
        for (offset, len) in segments_of(&r.expert, segment_len) {
            let chunk = r.chunk(episode_id, offset, len, s_dim, a_dim)?;
            let mut failure: Option<RunError> = None;
            let mut oracle = |seg: &Segment, _proposal: &[f32]| -> Option<Vec<f32>> {
                let start = offset + seg.origin().start;
                let mut labels = Vec::with_capacity(seg.len() * a_dim);
                for t in start..start + seg.len() {
                    match relabel(t) {
                        Ok(a) => labels.extend(a),
                        Err(e) => {
                            failure = Some(e);
                            return None;
                        }
                    }
                }
                Some(labels)
            };
            let filtered = f.filter_episode(&chunk, &mut oracle as &mut dyn RequeryOracle)?;
            if let Some(e) = failure {
                return Err(e);
            }
            out.stats.add(&filtered.stats);
            out.steps.extend(filtered.admitted.into_iter().map(|mut a| {
                a.index += offset;
                a
            }));
        }
        Ok(out)
    }
}

/// Candidate segments of an episode: every maximal run of expert steps, cut into pieces of `len`
/// steps with the remainder joined to the last piece (runs shorter than `len` stay whole and pass
/// through the filter). Returns `(start, length)` pairs in episode order.
pub(crate) fn segments_of(expert: &[bool], len: usize) -> Vec<(usize, usize)> {
    let len = len.max(1);
    let mut out = Vec::new();
    let mut t = 0;
    while t < expert.len() {
        if !expert[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < expert.len() && expert[t] {
            t += 1;
        }
        let run = t - start;
        if run < len {
            out.push((start, run));
            continue;
        }
        let pieces = run / len;
        for p in 0..pieces {
            let piece_len = if p + 1 == pieces { run - p * len } else { len };
            out.push((start + p * len, piece_len));
        }
    }
    out
}

/// Windows of `len` steps (stride ⌈len/2⌉) of the bootstrap demos, labelled with the majority expert
/// phase of their steps (ties → lowest phase index).
fn phase_segments(
    demos: &[Rollout],
    expert: &dyn Expert,
    len: usize,
    s_dim: usize,
    a_dim: usize,
) -> Result<(Vec<Segment>, Vec<usize>), RunError> {
    let stride = len.div_ceil(2).max(1);
    let (mut segs, mut labels) = (Vec::new(), Vec::new());
    for (i, d) in demos.iter().enumerate() {
        let ep = d.episode(i as u64, s_dim, a_dim)?;
        let mut start = 0;
        while start + len <= d.len() {
            let mut votes = vec![0usize; expert.phase_names().len().max(1)];
            for t in start..start + len {
                let p = expert.phase(&d.full_obs[t]);
                if p >= votes.len() {
                    votes.resize(p + 1, 0);
                }
                votes[p] += 1;
            }
            let best = votes
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
                .map(|(p, _)| p)
                .unwrap_or(0);
            segs.push(ep.segment(start, len, Source::Bootstrap)?);
            labels.push(best);
            start += stride;
        }
    }
    Ok((segs, labels))
}

#[cfg(test)]
mod tests {
    use super::segments_of;

    #[test]
    fn takeovers_are_cut_into_segments_of_l_to_2l_steps() {
        let flags: Vec<bool> = "..EEE.EEEEEEEEEEEEE..EEEEEEEE"
            .chars()
            .map(|c| c == 'E')
            .collect();
        // Runs: 2..5 (3 steps, short), 6..19 (13 steps → 5 + 8), 21..29 (8 steps → 8).
        assert_eq!(
            segments_of(&flags, 5),
            vec![(2, 3), (6, 5), (11, 8), (21, 8)]
        );
        assert_eq!(segments_of(&flags, 100), vec![(2, 3), (6, 13), (21, 8)]);
        assert!(segments_of(&[false; 4], 3).is_empty());
    }
}
