//! A policy folder's policy.json (format, sizes, training settings).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    stackplay_fuzz::put("policy/policy.json", data);
    let _ = stackplay::agents::policy::read_meta(&stackplay_fuzz::world().join("policy"));
});
