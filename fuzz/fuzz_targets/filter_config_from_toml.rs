#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| consistency_core_fuzz::harness_targets::filter_config_from_toml(data));
