//! Object files: RON, the checks of every value, and a mesh object's OBJ file and VHACD.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("assets/objects/fuzzed.ron", data);
    let _ = stackplay::objects::load_object(&path);
});
