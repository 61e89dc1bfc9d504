//! The rerun SDK under the names the `rerun` crate gives it. The recorder depends on rerun's
//! SDK crates alone (`re_sdk`, `re_sdk_types`, `re_chunk`): the umbrella crate also builds a
//! data store, a query engine and a catalogue client that a program which only logs never
//! runs (docs/performance.md). Here `rerun::Points3D` reads as in rerun's own documentation.

pub use re_chunk::TimeColumn;
pub use re_sdk::*;
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::components::{FillMode, TextLogLevel};
pub use re_sdk_types::datatypes::{ClassDescription, Quaternion, Rgba32, TensorBuffer, TensorData};
