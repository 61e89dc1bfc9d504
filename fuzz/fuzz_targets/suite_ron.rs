//! Novelty suite files: RON and the experiments' checks.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("assets/suites/fuzzed.ron", data);
    let _ = stackplay::novelty::suite::Suite::load(&path);
});
