//! A dataset's CSV: the header, every field, the episodes' order (its manifest valid).
#![no_main]
const MANIFEST: &[u8] = include_bytes!("../seeds/dataset_manifest/manifest.json");
libfuzzer_sys::fuzz_target!(|data: &[u8]| stackplay_fuzz::load_dataset(MANIFEST, data));
