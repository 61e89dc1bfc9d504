//! OBJ meshes: tobj's parser, the counts' bounds, the finite-vertex check and VHACD.
#![no_main]
use stackplay::objects::mesh::{Decomposition, load_mesh};
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    stackplay_fuzz::put("assets/objects/fuzzed.obj", data);
    let object = stackplay_fuzz::world().join("assets/objects/fuzzed.ron");
    let _ = load_mesh(&object, "fuzzed.obj", 0.1, &Decomposition::default());
});
