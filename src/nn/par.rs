//! How a pass uses threads: chosen per call by a [`Parallelism`] argument, never through
//! process-wide settings, so two networks in one process keep their own threading.

pub(crate) use gemm::Parallelism;

/// Element-wise passes shorter than this stay on one thread.
const PAR_MIN: usize = 1 << 15;

/// Number of pieces to split element-wise work of `len` values into.
pub(super) fn pieces(par: Parallelism, len: usize) -> usize {
    match par {
        Parallelism::Rayon(n) if len >= PAR_MIN => n.max(1),
        _ => 1,
    }
}

/// Piece length: `len / pieces`, rounded up to whole rows of `row` values.
pub(super) fn piece_len(len: usize, pieces: usize, row: usize) -> usize {
    let row = row.max(1);
    len.div_ceil(pieces.max(1)).div_ceil(row).max(1) * row
}

/// Runs `a` and `b`, side by side on the pool when `par` has threads.
pub(crate) fn join(par: Parallelism, a: impl FnOnce() + Send, b: impl FnOnce() + Send) {
    match par {
        Parallelism::None => {
            a();
            b();
        }
        Parallelism::Rayon(_) => {
            rayon::join(a, b);
        }
    }
}

/// The current rayon pool's threads as a [`Parallelism`] (see [`with_threads`]).
pub(crate) fn pool_parallelism() -> Parallelism {
    match rayon::current_num_threads() {
        0 | 1 => Parallelism::None,
        n => Parallelism::Rayon(n),
    }
}

/// Runs `f` on a dedicated rayon pool of `threads` threads (0 = all cores), so that the
/// products inside use exactly that many threads.
pub fn with_threads<R: Send>(
    threads: usize,
    f: impl FnOnce() -> R + Send,
) -> Result<R, rayon::ThreadPoolBuildError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok(pool.install(f))
}
