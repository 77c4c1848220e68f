//! `consistency-il calibrate`: prints the procedure of [`harness::experiment::calibrate`].

use anyhow::Result;
use clap::Args;
use harness::env::EnvKind;
use harness::experiment::calibrate::Calibration;
use harness::noise::Noise;
use harness::run::Profile;

/// Arguments of `consistency-il calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Environment: lander or panda.
    #[arg(long)]
    env: EnvKind,
    /// Calibration seeds start here (must be >= 1000: evaluation uses seeds 0, 1, 2, ...).
    #[arg(long, default_value_t = 1000)]
    first_seed: u64,
    /// Number of calibration seeds.
    #[arg(long, default_value_t = 2)]
    seeds: u64,
    /// Budget profile of the calibration runs.
    #[arg(long, default_value = "paper")]
    profile: Profile,
    /// Bootstrap-demo noise of the calibration runs.
    #[arg(long, default_value = "medium")]
    demo_noise: Noise,
    /// Online-feedback noise of the calibration runs.
    #[arg(long, default_value = "medium")]
    feedback_noise: Noise,
    /// Candidate target intervention rates α (stage 1).
    #[arg(long, value_delimiter = ',', default_value = "0.02,0.05,0.1")]
    rates: Vec<f32>,
    /// Candidate segment lengths L (stage 1).
    #[arg(long, value_delimiter = ',', default_value = "5,8")]
    lens: Vec<usize>,
    /// Candidate similarity thresholds τ_sim (stage 2).
    #[arg(long, value_delimiter = ',', default_value = "0.9,0.97,0.99")]
    tau_sims: Vec<f32>,
    /// Candidate action thresholds τ_a (stage 2).
    #[arg(long, value_delimiter = ',', default_value = "0.3,0.5")]
    tau_as: Vec<f32>,
}

/// `consistency-il calibrate`: one line per candidate and the chosen values.
pub fn calibrate(a: CalibrateArgs) -> Result<()> {
    let cal = Calibration {
        env: a.env,
        first_seed: a.first_seed,
        seeds: a.seeds,
        profile: a.profile,
        demo_noise: a.demo_noise,
        feedback_noise: a.feedback_noise,
        rates: a.rates,
        lens: a.lens,
        tau_sims: a.tau_sims,
        tau_as: a.tau_as,
    };
    cal.validate()?;
    let (first, last) = (cal.first_seed, cal.first_seed + cal.seeds - 1);
    println!(
        "stage 1: thrifty, demo noise {}, feedback noise {}, seeds {first}..{last}",
        cal.demo_noise, cal.feedback_noise
    );
    println!(
        "{:>8} {:>4} {:>9} {:>12} {:>12}",
        "alpha", "L", "success", "label_error", "expert_steps"
    );
    let (rate, len) = cal.stage1(&mut |r| {
        let (rate, len) = r.values;
        let s = r.score;
        println!(
            "{rate:>8} {len:>4} {:>9.3} {:>12.4} {:>12.1}",
            s.success, s.label_error, s.expert_steps
        );
    })?;
    println!("chosen: target_rate = {rate}, segment_len = {len}");
    println!("stage 2: full, same noise, target_rate {rate}, segment_len {len}");
    println!(
        "{:>8} {:>6} {:>9} {:>12} {:>12}",
        "tau_sim", "tau_a", "success", "label_error", "expert_steps"
    );
    let (tau_sim, tau_a) = cal.stage2((rate, len), &mut |r| {
        let (tau_sim, tau_a) = r.values;
        let s = r.score;
        println!(
            "{tau_sim:>8} {tau_a:>6} {:>9.3} {:>12.4} {:>12.1}",
            s.success, s.label_error, s.expert_steps
        );
    })?;
    println!("chosen: tau_sim = {tau_sim}, tau_a = {tau_a}");
    Ok(())
}
