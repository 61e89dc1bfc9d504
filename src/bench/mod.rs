//! The benchmarks behind `stackplay bench`, in one place: attempts per second of the
//! headless world (`sim`), TD3's gradient updates and a short training (`td3`), and the
//! classifier's training time (`classifier`). Each measures; none is a test
//! (docs/performance.md has their figures).

pub mod classifier;
pub mod sim;
pub mod td3;
