//! A sweep's plan.json, hand-edited with its hash updated to match (so the plan's own
//! checks are reached, not only the hash's).
#![no_main]
use sha2::Digest;
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let hash = format!("{:x}  plan.json\n", sha2::Sha256::digest(data));
    stackplay_fuzz::put("plan/plan.json", data);
    stackplay_fuzz::put("plan/plan.sha256", hash.as_bytes());
    let _ = stackplay::sweep::plan::Plan::load(&stackplay_fuzz::world().join("plan"));
});
