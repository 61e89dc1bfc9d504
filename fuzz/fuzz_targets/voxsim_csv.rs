//! VoxSim logs, either layout (the original's and the later one), as `import-voxsim` reads them.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = stackplay_fuzz::put("voxsim/fuzzed-2cubes.csv", data);
    for type_id in [0, 2] {
        let _ = stackplay::dataset::voxsim::read_voxsim_file(&path, type_id);
    }
});
