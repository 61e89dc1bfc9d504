//! Scene files: RON, then the checks of every value and the objects the scene names.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("scenes/fuzzed.ron", data);
    let _ = stackplay::scene::Scene::load(&path);
});
