#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| consistency_core_fuzz::targets::decide_from_bytes(data));
