//! Study files (what `stackplay paper` runs): RON and every check of the plan.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("studies/fuzzed.ron", data);
    let _ = stackplay::study::plan::Study::load(&path);
});
