//! Window scripts (`stackplay gui --script`): RON into typed commands, paths resolved.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("scripts/fuzzed.ron", data);
    let _ = stackplay::command::read_script(&path);
});
