//! Whether the window tests can run on this machine: they open a real window under Xvfb
//! with a Vulkan driver (Mesa's software one works). Where either is missing, the tests are
//! compiled as ignored, with the reason and the packages that let them run, so the plain
//! `cargo test --release` passes on a bare machine and runs them where the packages are.
//! Installing the packages changes the folders watched below, which reruns this script.

use std::path::Path;

/// Where Vulkan's loader looks for drivers (ICD manifests).
const ICD_DIRS: [&str; 2] = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d"];

fn main() {
    println!("cargo::rustc-check-cfg=cfg(stackplay_window_tests)");
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=PATH");
    let path = std::env::var_os("PATH").unwrap_or_default();
    let bins: Vec<_> = std::env::split_paths(&path).collect();
    for dir in bins
        .iter()
        .map(|p| p.as_path())
        .chain(ICD_DIRS.map(Path::new))
    {
        if dir.is_dir() {
            println!("cargo::rerun-if-changed={}", dir.display());
        }
    }
    let xvfb = bins.iter().any(|d| d.join("xvfb-run").is_file());
    let vulkan = ICD_DIRS
        .iter()
        .any(|d| std::fs::read_dir(d).is_ok_and(|mut entries| entries.next().is_some()));
    if xvfb && vulkan {
        println!("cargo::rustc-cfg=stackplay_window_tests");
    }
}
