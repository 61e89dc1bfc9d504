//! Layer sizes of the classifier: the fixed architecture constants, the [`CnnShape`] of an
//! input width, and the parameter offsets and buffer sizes the passes derive from it.

use super::CnnError;

/// Filters of the first convolution.
pub const CONV1_FILTERS: usize = 256;
/// Stride of the first convolution.
pub const CONV1_STRIDE: usize = 8;
/// Filters of the second convolution.
pub const CONV2_FILTERS: usize = 128;
/// Kernel size of the second convolution.
pub const CONV2_KERNEL: usize = 4;
/// Stride of the second convolution.
pub const CONV2_STRIDE: usize = 2;
// The pair blocks of the second convolution need kernel = 2 x stride.
const _: () = assert!(CONV2_KERNEL == 2 * CONV2_STRIDE);

/// Width of both hidden linear layers; the second one's output is the embedding.
pub const HIDDEN: usize = 64;

/// Values of one pair of first-layer positions (the second convolution's stride).
pub(super) const PAIR: usize = CONV2_STRIDE * CONV1_FILTERS;
/// Values of one second-layer window.
pub(super) const WINDOW2: usize = CONV2_KERNEL * CONV1_FILTERS;

/// Output length of a 1D convolution without padding: `(input - kernel) / stride + 1`
/// (0 when the kernel does not fit).
pub fn conv_out_len(input: usize, kernel: usize, stride: usize) -> usize {
    if input < kernel || stride == 0 {
        0
    } else {
        (input - kernel) / stride + 1
    }
}

/// Shape of the network for episodes of `channels` features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CnnShape {
    /// Features per row `c` (kernel size of the first convolution).
    pub channels: usize,
    /// Input length `10 * c`.
    pub input_len: usize,
    /// Output length of the first convolution (22 for c = 19).
    pub conv1_len: usize,
    /// Output length of the second convolution (10 for c = 19).
    pub conv2_len: usize,
    /// Number of classes.
    pub classes: usize,
}

impl CnnShape {
    /// Shape for inputs of `input_len` values with `channels` features per row.
    pub fn new(input_len: usize, channels: usize, classes: usize) -> Result<Self, CnnError> {
        let conv1_len = conv_out_len(input_len, channels, CONV1_STRIDE);
        let conv2_len = conv_out_len(conv1_len, CONV2_KERNEL, CONV2_STRIDE);
        if channels == 0 || conv2_len == 0 {
            return Err(CnnError::InputTooShort {
                width: input_len,
                channels,
            });
        }
        Ok(Self {
            channels,
            input_len,
            conv1_len,
            conv2_len,
            classes,
        })
    }
}

/// Where each layer's parameters lie in the flat parameter vector. The order is the
/// initialisation order: first convolution (bias as last row), second convolution's two
/// kernel halves (stacked: one `[1024, 128]` matrix) and bias, then weight and bias of each
/// linear layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Offsets {
    pub(super) w1: usize,
    pub(super) w2: usize,
    pub(super) b2: usize,
    pub(super) w3: usize,
    pub(super) b3: usize,
    pub(super) w4: usize,
    pub(super) b4: usize,
    pub(super) w5: usize,
    pub(super) b5: usize,
    pub(super) total: usize,
}

impl Offsets {
    pub(super) fn new(s: &CnnShape) -> Self {
        let w1 = 0;
        let w2 = w1 + (s.channels + 1) * CONV1_FILTERS;
        let b2 = w2 + WINDOW2 * CONV2_FILTERS;
        let w3 = b2 + CONV2_FILTERS;
        let b3 = w3 + s.conv2_len * CONV2_FILTERS * HIDDEN;
        let w4 = b3 + HIDDEN;
        let b4 = w4 + HIDDEN * HIDDEN;
        let w5 = b4 + HIDDEN;
        let b5 = w5 + HIDDEN * s.classes;
        Self {
            w1,
            w2,
            b2,
            w3,
            b3,
            w4,
            b4,
            w5,
            b5,
            total: b5 + s.classes,
        }
    }
}

/// Sizes derived from a [`CnnShape`] that the passes use.
#[derive(Debug, Clone, Copy)]
pub(super) struct Dims {
    /// Values of a first-layer window plus the bias input (`c + 1`).
    pub(super) c1: usize,
    /// First-layer positions the second layer reads: `2 * pairs`.
    pub(super) used: usize,
    /// Position pairs the second layer reads: `conv2_len + 1`.
    pub(super) pairs: usize,
    /// Second-layer output length.
    pub(super) len2: usize,
    /// Flattened second-layer output per episode.
    pub(super) flat: usize,
    pub(super) classes: usize,
}

impl Dims {
    pub(super) fn new(s: &CnnShape) -> Self {
        let pairs = s.conv2_len + 1;
        Self {
            c1: s.channels + 1,
            used: CONV2_STRIDE * pairs,
            pairs,
            len2: s.conv2_len,
            flat: s.conv2_len * CONV2_FILTERS,
            classes: s.classes,
        }
    }
}
