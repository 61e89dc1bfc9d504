//! A dataset's manifest: JSON, its format, columns and the files it names (its CSV valid).
#![no_main]
const CSV: &[u8] = include_bytes!("../seeds/dataset_csv/cube.csv");
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    stackplay_fuzz::put("dataset/manifest.json", data);
    stackplay_fuzz::put("dataset/cube.csv", CSV);
    let _ = stackplay::dataset::Dataset::load(&stackplay_fuzz::world().join("dataset"));
});
