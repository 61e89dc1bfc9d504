//! A logging call that fails (a value rerun cannot serialise) loses that entry, not the
//! run: the first failure of the process is reported once on stderr, as a warning, and
//! the work goes on. Nothing is dropped without a word.

use std::sync::atomic::{AtomicBool, Ordering};

static WARNED: AtomicBool = AtomicBool::new(false);

/// Passes `result` on, warning once per process if it is the first failed logging call.
pub(super) fn logged<T, E: std::fmt::Display>(result: Result<T, E>) -> Option<T> {
    match result {
        Ok(v) => Some(v),
        Err(e) => {
            if !WARNED.swap(true, Ordering::Relaxed) {
                eprintln!(
                    "warning: rerun: a logging call failed ({e}); the run goes on, the recording lacks that entry (later failures are not reported again)"
                );
            }
            None
        }
    }
}
