//! The small network core the CNN and TD3 share: strided matrix products on the gemm crate
//! with threading chosen per call, dense layers forward and backward, activations, Adam and
//! torch's default initialisation.
//!
//! Written by hand on preallocated `f32` buffers because for these small networks a general
//! autograd graph costs more in allocation (page faults, zeroing) than the arithmetic does;
//! both users check it against candle's autograd (`novelty::cnn::oracle`,
//! `agents::td3::oracle`). Every product splits its output (never its inner dimension) over
//! threads and every other pass is element-wise, so results are bit-identical on any number
//! of threads.

/// Defines `$name`, which runs the `#[inline(always)]` kernel `$kernel` compiled for
/// AVX-512 where the CPU has it (runtime check) and for the baseline target elsewhere. The
/// kernels are element-wise (no reordered sums), so both give the same bits.
macro_rules! simd_dispatch {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),*) => $kernel:ident) => {
        $(#[$doc])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn wide($($arg: $ty),*) {
                    $kernel($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    unsafe { wide($($arg),*) };
                    return;
                }
            }
            $kernel($($arg),*)
        }
    };
}

mod act;
mod adam;
mod dense;
mod init;
mod matmul;
mod par;

pub use act::Activation;
pub(crate) use act::{act_grad, bias_act, par_act_grad, par_bias_act};
pub use adam::{Adam, AdamConfig};
pub(crate) use dense::{Dense, col_sums, dense_backward, dense_forward};
pub(crate) use init::torch_uniform;
pub(crate) use matmul::{View, matmul};
pub use par::with_threads;
pub(crate) use par::{Parallelism, join, pool_parallelism};
