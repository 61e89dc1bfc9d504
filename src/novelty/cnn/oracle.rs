//! candle's autograd as an independent oracle for the classifier's hand-written passes: the
//! same network, built with candle (`candle_nn::Linear`, `candle_nn::loss::cross_entropy`,
//! `Var` and `backward`) from the same weights in torch's layout, must give the same loss,
//! the same gradient of every parameter and the same Adam step (candle's AdamW with weight
//! decay 0). Tolerance: per parameter tensor, every element within 1e-4 of the tensor's
//! largest magnitude in candle.
//!
//! The forward pass is checked with candle's own `conv1d`. For gradients the convolutions
//! are written as candle's `narrow` + `matmul` (the same function, checked against
//! `conv1d` below): candle 0.11's `conv1d` backward gives wrong kernel gradients for
//! strides above 1 (our w1[0] here: -7.330e-4 by finite differences and by our pass,
//! +8.730e-4 by candle's conv1d backward).

use candle_core::{Device, Tensor, Var};
use candle_nn::{Module, Optimizer};

use super::tests::{encoded, loss};
use super::*;

/// Our parameter vector `p` (or a gradient in its layout) as torch-layout tensors:
/// conv1 weight `[256, 1, c]` and bias, conv2 weight `[128, 256, 4]` and bias, then each
/// linear layer's weight `[out, in]` (the first one's inputs in torch's channel-major
/// flatten order) and bias.
fn torch_layout(net: &Cnn, p: &[f32]) -> Vec<(Vec<f32>, Vec<usize>)> {
    let (s, o) = (net.shape, net.offsets);
    let (c, f1, f2, len2, k) = (
        s.channels,
        CONV1_FILTERS,
        CONV2_FILTERS,
        s.conv2_len,
        s.classes,
    );
    let w1 = (0..f1)
        .flat_map(|f| (0..c).map(move |t| p[o.w1 + t * f1 + f]))
        .collect();
    let b1 = (0..f1).map(|f| p[o.w1 + c * f1 + f]).collect();
    let w2 = (0..f2)
        .flat_map(|q| {
            (0..f1).flat_map(move |ch| {
                (0..CONV2_KERNEL).map(move |t| p[o.w2 + (t * f1 + ch) * f2 + q])
            })
        })
        .collect();
    let w3 = (0..HIDDEN)
        .flat_map(|h| {
            (0..f2).flat_map(move |q| (0..len2).map(move |j| p[o.w3 + (j * f2 + q) * HIDDEN + h]))
        })
        .collect();
    let lin = |w: usize, inputs: usize, out: usize| -> Vec<f32> {
        (0..out)
            .flat_map(|q| (0..inputs).map(move |i| p[w + i * out + q]))
            .collect()
    };
    let seg = |a: usize, n: usize| p[a..a + n].to_vec();
    vec![
        (w1, vec![f1, 1, c]),
        (b1, vec![f1]),
        (w2, vec![f2, f1, CONV2_KERNEL]),
        (seg(o.b2, f2), vec![f2]),
        (w3, vec![HIDDEN, f2 * len2]),
        (seg(o.b3, HIDDEN), vec![HIDDEN]),
        (lin(o.w4, HIDDEN, HIDDEN), vec![HIDDEN, HIDDEN]),
        (seg(o.b4, HIDDEN), vec![HIDDEN]),
        (lin(o.w5, HIDDEN, k), vec![k, HIDDEN]),
        (seg(o.b5, k), vec![k]),
    ]
}

const NAMES: [&str; 10] = ["w1", "b1", "w2", "b2", "w3", "b3", "w4", "b4", "w5", "b5"];

fn vars(net: &Cnn) -> Vec<Var> {
    torch_layout(net, &net.params)
        .into_iter()
        .map(|(v, shape)| Var::from_slice(&v, shape.as_slice(), &Device::Cpu).expect("var"))
        .collect()
}

/// How the oracle computes a convolution.
#[derive(Debug, Clone, Copy)]
enum Conv {
    /// candle's `conv1d`.
    Candle,
    /// Windows cut with `narrow`, stacked, and one `matmul` with the kernel.
    Unfolded,
}

/// `x [n, c_in, len]` convolved with `w [c_out, c_in, k]` at `stride`, no padding.
fn conv1d(x: &Tensor, w: &Tensor, stride: usize, how: Conv) -> Tensor {
    if let Conv::Candle = how {
        return x.conv1d(w, 0, stride, 1, 1).expect("conv1d");
    }
    let (n, c_in, len) = x.dims3().expect("x");
    let (c_out, _, k) = w.dims3().expect("w");
    let out = (len - k) / stride + 1;
    let cols: Vec<Tensor> = (0..out)
        .map(|j| x.narrow(2, j * stride, k).expect("narrow"))
        .collect();
    let windows = Tensor::stack(&cols, 1)
        .and_then(|t| t.reshape((n * out, c_in * k)))
        .expect("windows");
    let kernel = w
        .reshape((c_out, c_in * k))
        .and_then(|t| t.t())
        .expect("kernel");
    windows
        .matmul(&kernel)
        .and_then(|z| z.reshape((n, out, c_out)))
        .and_then(|z| z.transpose(1, 2))
        .and_then(|z| z.contiguous())
        .expect("conv")
}

/// The mean cross-entropy of the torch-layout network on episodes `x` with `labels`.
fn candle_loss(v: &[Var], act: Activation, x: &Encoded, labels: &[u32]) -> Tensor {
    candle_loss_with(v, act, x, labels, Conv::Unfolded)
}

fn candle_loss_with(v: &[Var], act: Activation, x: &Encoded, labels: &[u32], how: Conv) -> Tensor {
    let dev = Device::Cpu;
    let a = |t: Tensor| {
        match act {
            Activation::Tanh | Activation::ExactTanh => t.tanh(),
            Activation::Relu => t.relu(),
        }
        .expect("activation")
    };
    let input = Tensor::from_slice(&x.data, (x.len(), 1, x.width), &dev).expect("input");
    let bias3 = |b: &Var| {
        b.as_tensor()
            .reshape((1, b.dim(0).expect("dim"), 1))
            .expect("b")
    };
    let conv = |x: &Tensor, w: &Var, b: &Var, stride: usize| {
        let z = conv1d(x, w.as_tensor(), stride, how);
        a(z.broadcast_add(&bias3(b)).expect("bias"))
    };
    let h1 = conv(&input, &v[0], &v[1], CONV1_STRIDE);
    let h2 = conv(&h1, &v[2], &v[3], CONV2_STRIDE);
    let flat = h2.flatten_from(1).expect("flatten");
    let linear = |w: &Var, b: &Var| {
        candle_nn::Linear::new(w.as_tensor().clone(), Some(b.as_tensor().clone()))
    };
    let h3 = a(linear(&v[4], &v[5]).forward(&flat).expect("linear"));
    let h4 = a(linear(&v[6], &v[7]).forward(&h3).expect("linear"));
    let logits = linear(&v[8], &v[9]).forward(&h4).expect("linear");
    let target = Tensor::from_slice(labels, labels.len(), &dev).expect("labels");
    candle_nn::loss::cross_entropy(&logits, &target).expect("cross entropy")
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all()
        .and_then(|t| t.to_vec1::<f32>())
        .expect("values")
}

/// Whether every tensor of `ours` matches `theirs` within 1e-4 of the tensor's largest
/// magnitude; the first mismatch otherwise.
fn compare(what: &str, ours: &[Vec<f32>], theirs: &[Vec<f32>]) -> Result<(), String> {
    for ((name, a), b) in NAMES.iter().zip(ours).zip(theirs) {
        let scale = b.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        if scale < 1e-6 {
            return Err(format!(
                "{what} {name}: all near zero ({scale}); the check would be empty"
            ));
        }
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            if (x - y).abs() > 1e-4 * scale {
                return Err(format!(
                    "{what} {name}[{i}]: ours {x}, candle {y} (scale {scale})"
                ));
            }
        }
    }
    Ok(())
}

fn labels(n: usize, classes: usize) -> Vec<u32> {
    (0..n).map(|i| ((i * 7 + 3) % classes) as u32).collect()
}

/// The shapes of both protocols: 19 features with tanh (reference), 16 with ReLU (paper).
const CASES: [(usize, usize, Activation); 2] =
    [(19, 2, Activation::Tanh), (16, 4, Activation::Relu)];

#[test]
fn loss_and_every_gradient_match_candles_autograd() {
    for (c, classes, act) in CASES {
        let s = CnnShape::new(10 * c, c, classes).expect("shape");
        let net = Cnn::new(s, act, 5).expect("net");
        let x = encoded(12, 10 * c, c);
        let y = labels(12, classes);
        let mut g = vec![0.0; net.offsets.total];
        let ours = loss(&net, &x, &y, Some(&mut g));
        let v = vars(&net);
        let l = candle_loss(&v, act, &x, &y);
        let theirs = l.to_scalar::<f32>().expect("loss");
        assert!(
            (ours - theirs).abs() <= 1e-4 * theirs.abs(),
            "{act:?}: loss {ours} vs {theirs}"
        );
        let grads = l.backward().expect("backward");
        let cg: Vec<Vec<f32>> = v
            .iter()
            .map(|v| values(grads.get(v).expect("grad")))
            .collect();
        let og: Vec<Vec<f32>> = torch_layout(&net, &g).into_iter().map(|t| t.0).collect();
        compare(&format!("{act:?} gradient"), &og, &cg).unwrap_or_else(|e| panic!("{e}"));
        // the comparison can fail: one component off by 1% of its tensor's scale
        let mut wrong = og.clone();
        let scale = wrong[4].iter().fold(0.0f32, |m, x| m.max(x.abs()));
        wrong[4][17] += 0.01 * scale;
        assert!(
            compare("perturbed", &wrong, &cg).is_err(),
            "{act:?}: a wrong gradient passed"
        );
    }
}

/// One Adam step on the same gradient (ours): our optimiser against candle's AdamW.
#[test]
fn one_adam_step_matches_candles_adamw_without_weight_decay() {
    for (c, classes, act) in CASES {
        let s = CnnShape::new(10 * c, c, classes).expect("shape");
        let mut net = Cnn::new(s, act, 9).expect("net");
        let x = encoded(10, 10 * c, 2 * c);
        let y = labels(10, classes);
        let mut g = vec![0.0; net.offsets.total];
        loss(&net, &x, &y, Some(&mut g));
        let v = vars(&net);
        // candle's gradient store, holding our gradient for every var
        let mut store = candle_loss(&v, act, &x, &y).backward().expect("backward");
        for (var, (grad, shape)) in v.iter().zip(torch_layout(&net, &g)) {
            let t = Tensor::from_vec(grad, shape.as_slice(), &Device::Cpu).expect("grad");
            store.insert(var.as_tensor(), t);
        }
        // not torch's defaults, so that the step shows the config's values are the ones used
        let adam = AdamConfig {
            lr: 2e-3,
            beta1: 0.8,
            beta2: 0.99,
            eps: 1e-6,
        };
        let cfg = TrainConfig {
            epochs: 1,
            batch_size: 10,
            shuffle: false,
            adam,
            until_loss: None,
        };
        net.train(&x, &y, &cfg, 0, |_, _| {}).expect("train");
        let params = candle_nn::ParamsAdamW {
            lr: adam.lr,
            beta1: adam.beta1,
            beta2: adam.beta2,
            eps: adam.eps,
            weight_decay: 0.0,
        };
        let mut opt = candle_nn::AdamW::new(v.clone(), params).expect("adamw");
        opt.step(&store).expect("step");
        let theirs: Vec<Vec<f32>> = v.iter().map(|v| values(v.as_tensor())).collect();
        let ours: Vec<Vec<f32>> = torch_layout(&net, &net.params)
            .into_iter()
            .map(|t| t.0)
            .collect();
        compare(&format!("{act:?} after one step"), &ours, &theirs)
            .unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn the_weights_are_torchs_conv1d_and_linear_layout() {
    // candle shares torch's layout: our forward pass on the permuted weights is candle's
    let (c, classes, act) = CASES[0];
    let s = CnnShape::new(10 * c, c, classes).expect("shape");
    let net = Cnn::new(s, act, 1).expect("net");
    let x = encoded(3, 10 * c, 0);
    let v = vars(&net);
    let first = candle_loss_with(&v, act, &x, &[0, 1, 0], Conv::Candle)
        .to_scalar::<f32>()
        .expect("loss");
    let ours = loss(&net, &x, &[0, 1, 0], None);
    assert!(
        (first - ours).abs() <= 1e-5 * first.abs(),
        "{ours} vs {first}"
    );
    // the unfolded convolution the gradient checks use is candle's conv1d
    let unfolded = candle_loss(&v, act, &x, &[0, 1, 0])
        .to_scalar::<f32>()
        .expect("loss");
    assert!(
        (first - unfolded).abs() <= 1e-6 * first.abs(),
        "{unfolded} vs {first}"
    );
    // and a layout that differs only by a transposed first kernel is not the same network
    let mut t = torch_layout(&net, &net.params);
    let (w1, _) = &mut t[0];
    w1.swap(0, 1);
    let swapped: Vec<Var> = t
        .into_iter()
        .map(|(v, sh)| Var::from_slice(&v, sh.as_slice(), &Device::Cpu).expect("var"))
        .collect();
    let other = candle_loss(&swapped, act, &x, &[0, 1, 0])
        .to_scalar::<f32>()
        .expect("loss");
    assert_ne!(other, first);
}
