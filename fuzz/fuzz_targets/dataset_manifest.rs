//! A dataset's manifest: JSON, its format, columns and the files it names (its CSV valid).
#![no_main]
const CSV: &[u8] = include_bytes!("../seeds/dataset_csv/cube.csv");
libfuzzer_sys::fuzz_target!(|data: &[u8]| stackplay_fuzz::load_dataset(data, CSV));
