//! Sweep files: RON, the factors' checks, and the study and scenes they name.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("studies/fuzzed-sweep.ron", data);
    let _ = stackplay::sweep::file::Sweep::load(&path);
});
