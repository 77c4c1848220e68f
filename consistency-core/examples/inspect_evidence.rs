//! Inspect a decision's evidence and print why it was made.
//!
//! A memory holds trusted bootstrap segments from two contexts. Five candidate takeovers (a novel
//! context, a consistent one, one with a single hesitant label, one with jittery labels, and one
//! pushing the wrong way) are decided by each rule family, and every decision is explained from its
//! [`Evidence`] alone: nothing is recomputed. Each decision is then applied with [`resolve`].
//!
//! Run with `cargo run -p consistency-core --example inspect_evidence`.

use consistency_core::*;

/// Steps per segment.
pub const L: usize = 6;

/// One candidate decided by one rule.
#[derive(Debug, Clone)]
pub struct Row {
    /// The candidate's name.
    pub candidate: &'static str,
    /// The rule's name.
    pub rule: &'static str,
    /// The decision, with its evidence.
    pub decision: Decision,
    /// Why, in words, built from the decision only.
    pub why: String,
    /// The decision applied to the candidate (a requery substitutes the rule's proposal).
    pub resolved: Resolved,
}

/// A segment of `L` steps in the context `state` (2-D), with the given actions (1-D each).
fn segment(state: [f32; 2], actions: [f32; L]) -> Result<Segment> {
    let states: Vec<Vec<f32>> = vec![state.to_vec(); L];
    let actions: Vec<Vec<f32>> = actions.iter().map(|&a| vec![a]).collect();
    Segment::from_rows(&states, &actions, &[0.0; L], Origin::default())
}

/// Explains a decision from its evidence; `cfg` supplies the thresholds for the wording.
pub fn explain(decision: &Decision, cfg: &ConsistencyConfig) -> String {
    let e = decision.evidence();
    let s_hat = e
        .max_similarity
        .map_or("n/a".to_string(), |s| format!("{s:.3}"));
    let n = e.neighbours.len();
    let conflicting = e.neighbours.iter().filter(|nb| nb.conflicting).count();
    let gaps: Vec<String> = e
        .neighbours
        .iter()
        .map(|nb| format!("{:.2}", nb.action_gap))
        .collect();
    let reference = e
        .reference
        .map_or("none".to_string(), |id| id.0.to_string());
    match decision {
        Decision::Keep { reason, .. } => match reason {
            KeepReason::AdmitAll => "admit-all rule: nothing is checked".to_string(),
            KeepReason::EmptyMemory => "memory empty: nothing to compare with".to_string(),
            KeepReason::NovelContext => {
                format!("novel context: max similarity {s_hat} < tau_sim {}", cfg.tau_sim)
            }
            KeepReason::Consistent => format!(
                "consistent: {n} similar neighbours (mean-action gaps [{}]), every step within tau_a {} of reference #{reference}",
                gaps.join(", "),
                cfg.tau_a
            ),
            KeepReason::SupportedContext => format!(
                "supported context: max similarity {s_hat} >= tau_sim {} (actions not compared)",
                cfg.tau_sim
            ),
            other => format!("kept ({other:?}), max similarity {s_hat}"),
        },
        Decision::Discard { reason, .. } => match reason {
            DiscardReason::Conflict => format!(
                "conflict: {conflicting} of {n} similar neighbours differ in mean action by more than tau_a {} (gaps [{}]); fraction {:.2} >= tau_frac {}",
                cfg.tau_a,
                gaps.join(", "),
                e.conflict_fraction,
                cfg.tau_frac
            ),
            DiscardReason::Unsupported => format!(
                "unsupported: max similarity {s_hat} < tau_sim {}, no trusted context",
                cfg.tau_sim
            ),
            other => format!("discarded ({other:?})"),
        },
        Decision::Correct {
            steps, replacement, ..
        } => format!(
            "correct: step(s) {steps:?} are more than tau_a {} from reference #{reference} (step gaps [{}]); replaced by {replacement:?}",
            cfg.tau_a,
            e.step_gaps
                .iter()
                .map(|g| format!("{g:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Decision::Requery { outliers, .. } => format!(
            "requery: {} outlier steps {outliers:?} exceed the correction budget max(1, floor(rho*L)) = {}; the reference #{reference} proposes a full chunk",
            outliers.len(),
            ((cfg.rho * L as f32).floor() as usize).max(1)
        ),
    }
}

/// Decides five candidates with each rule family and explains every decision.
///
/// # Errors
/// Only on invalid inputs, which this example does not build.
pub fn run() -> Result<Vec<Row>> {
    // Context only: the states are embedded, the actions are what the rule compares.
    let encoder = MeanPoolEncoder::new(2, 1).with_action_weight(0.0)?;
    let mut memory = CosineMemory::new(encoder.dim())?;
    // Context "east": the expert pushes +1. Context "north": the expert pushes -0.5.
    for (state, a) in [
        ([1.0, 0.0], 1.0),
        ([1.0, 0.05], 0.95),
        ([1.0, -0.05], 1.05),
        ([0.0, 1.0], -0.5),
    ] {
        let seg = segment(state, [a; L])?;
        memory.insert(seg.clone(), &encoder.encode(&seg)?)?;
    }

    let candidates: [(&'static str, Segment); 5] = [
        ("novel (west)", segment([-1.0, 0.0], [-1.0; L])?),
        (
            "consistent",
            segment([1.0, 0.02], [1.0, 1.0, 0.9, 1.0, 1.1, 1.0])?,
        ),
        (
            "one hesitation",
            segment([1.0, 0.02], [1.0, 1.0, 0.0, 1.0, 1.0, 1.0])?,
        ),
        (
            "jittery",
            segment([1.0, 0.02], [1.0, 0.5, 1.5, 0.5, 1.5, 1.0])?,
        ),
        ("wrong way", segment([1.0, 0.02], [-1.0; L])?),
    ];

    let cfg = ConsistencyConfig::default();
    let rules: [(&'static str, Box<dyn AdmissionRule>); 3] = [
        ("AdmitAll", Box::new(AdmitAll)),
        (
            "SimilarityGate",
            Box::new(SimilarityGate::new(cfg.tau_sim)?),
        ),
        ("ConsistencyRule", Box::new(ConsistencyRule::new(cfg)?)),
    ];

    let mut rows = Vec::new();
    for (candidate, seg) in &candidates {
        let z = encoder.encode(seg)?;
        for (rule_name, rule) in &rules {
            let decision = rule.decide(seg, &z, &memory)?;
            let why = explain(&decision, &cfg);
            let resolved = resolve(&decision, seg, RequeryPolicy::Substitute, &mut NoOracle)?;
            rows.push(Row {
                candidate,
                rule: rule_name,
                decision,
                why,
                resolved,
            });
        }
    }
    Ok(rows)
}

fn main() -> Result<()> {
    for row in run()? {
        println!(
            "{:<15} {:<16} {:<8} {:<19} {}",
            row.candidate,
            row.rule,
            row.decision.kind().name(),
            format!("{:?}", row.resolved.outcome),
            row.why
        );
    }
    Ok(())
}
