//! The run's random streams: every random choice of a run comes from a generator seeded by
//! [`derive_seed`]`(seed, stream, index)`, one stream per purpose, so that for one seed every method
//! sees the same demos, the same iteration-0 policy and the same evaluation episodes.

use rand::rngs::StdRng;
use rand::SeedableRng;

/// Independent random streams of a run, derived from the run seed.
pub(crate) mod stream {
    pub const DEMO_ENV: u64 = 1;
    pub const DEMO_NOISE: u64 = 2;
    pub const FEEDBACK_NOISE: u64 = 3;
    pub const ONLINE_ENV: u64 = 4;
    pub const EVAL_ENV: u64 = 5;
    pub const POLICY_INIT: u64 = 6;
    pub const POLICY_TRAIN: u64 = 7;
    pub const CRITIC_INIT: u64 = 8;
    pub const CRITIC_TRAIN: u64 = 9;
    pub const ENCODER: u64 = 10;
    pub const HOLDOUT: u64 = 11;
    pub const FINAL_EVAL_ENV: u64 = 12;
    pub const IDM_INIT: u64 = 13;
    pub const IDM_TRAIN: u64 = 14;
    pub const FORWARD_INIT: u64 = 15;
    pub const FORWARD_TRAIN: u64 = 16;
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 64-bit seed for item `index` of random stream `stream` of run `seed`.
pub fn derive_seed(seed: u64, stream: u64, index: u64) -> u64 {
    splitmix64(splitmix64(seed ^ splitmix64(stream)) ^ index)
}

/// The generator of item `index` of `stream` of run `seed`.
pub(crate) fn rng(seed: u64, stream: u64, index: u64) -> StdRng {
    StdRng::seed_from_u64(derive_seed(seed, stream, index))
}
