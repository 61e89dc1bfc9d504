//! Unit tests of the classifier: layer sizes, the batched forward pass against a direct
//! convolution, the backward pass against finite differences, training and determinism.

use super::backward::softmax_cross_entropy;
use super::shape::Dims;
use super::work::{Work, arrange};
use super::*;
use crate::nn::Parallelism;

pub(super) fn encoded(n: usize, width: usize, salt: usize) -> Encoded {
    Encoded {
        width,
        data: (0..n * width)
            .map(|i| (((i * 7919 + salt) % 1000) as f32 / 500.0 - 1.0) * 1.5)
            .collect(),
        episodes: (0..n as u32).collect(),
    }
}

#[test]
fn layer_output_lengths_for_19_features() {
    let s = CnnShape::new(190, 19, 2).expect("shape");
    assert_eq!((s.conv1_len, s.conv2_len), (22, 10));
    let s16 = CnnShape::new(160, 16, 3).expect("shape");
    assert_eq!((s16.conv1_len, s16.conv2_len), (19, 8));
    assert!(CnnShape::new(20, 19, 2).is_err());
    let net = Cnn::new(s, Activation::Tanh, 1).expect("net");
    let x = Encoded {
        width: 190,
        data: (0..380).map(|i| (i as f32 * 0.01).sin()).collect(),
        episodes: vec![0, 1],
    };
    let w = net.windows(&x).expect("windows");
    assert_eq!(w.dims(), &[2, 22, 20]);
    let (e, l) = net.forward(&w).expect("forward");
    assert_eq!((e.dims(), l.dims()), (&[2, 64][..], &[2, 2][..]));
    let out = net.outputs(&x).expect("outputs");
    assert_eq!(
        e.flatten_all().and_then(|t| t.to_vec1::<f32>()).ok(),
        Some(out.embeddings)
    );
    assert_eq!(
        l.flatten_all().and_then(|t| t.to_vec1::<f32>()).ok(),
        Some(out.logits)
    );
}

/// Direct (torch-layout) evaluation of the network: loops over filters and taps.
fn naive_forward(net: &Cnn, episode: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (s, o, p, act) = (net.shape, net.offsets, &net.params, net.activation);
    let c = s.channels;
    let h1: Vec<Vec<f32>> = (0..s.conv1_len)
        .map(|j| {
            (0..CONV1_FILTERS)
                .map(|f| {
                    let mut z = p[o.w1 + c * CONV1_FILTERS + f];
                    for t in 0..c {
                        z += p[o.w1 + t * CONV1_FILTERS + f] * episode[j * CONV1_STRIDE + t];
                    }
                    act.value(z)
                })
                .collect()
        })
        .collect();
    let mut flat = Vec::new();
    for j in 0..s.conv2_len {
        for f in 0..CONV2_FILTERS {
            let mut z = p[o.b2 + f];
            for t in 0..CONV2_KERNEL {
                for ch in 0..CONV1_FILTERS {
                    z += p[o.w2 + (t * CONV1_FILTERS + ch) * CONV2_FILTERS + f]
                        * h1[j * CONV2_STRIDE + t][ch];
                }
            }
            flat.push(act.value(z));
        }
    }
    let linear = |x: &[f32], w: usize, b: usize, out: usize, a: bool| -> Vec<f32> {
        (0..out)
            .map(|k| {
                let mut z = p[b + k];
                for (i, xi) in x.iter().enumerate() {
                    z += xi * p[w + i * out + k];
                }
                if a { act.value(z) } else { z }
            })
            .collect()
    };
    let h3 = linear(&flat, o.w3, o.b3, HIDDEN, true);
    let h4 = linear(&h3, o.w4, o.b4, HIDDEN, true);
    let logits = linear(&h4, o.w5, o.b5, s.classes, false);
    (h4, logits)
}

#[test]
fn batched_forward_matches_a_direct_convolution() {
    // 72 values, 4 features: 9 first-layer positions (the last unused), 3 second-layer
    for (width, c, act) in [
        (72, 4, Activation::Tanh),
        (64, 4, Activation::Relu),
        (190, 19, Activation::Tanh),
    ] {
        let s = CnnShape::new(width, c, 3).expect("shape");
        let net = Cnn::new(s, act, 11).expect("net");
        let x = encoded(5, width, 3);
        let out = net.outputs(&x).expect("outputs");
        for i in 0..x.len() {
            let (e, l) = naive_forward(&net, x.row(i));
            let got_e = &out.embeddings[i * HIDDEN..(i + 1) * HIDDEN];
            let got_l = &out.logits[i * 3..(i + 1) * 3];
            for (a, b) in got_e.iter().chain(got_l).zip(e.iter().chain(&l)) {
                assert!((a - b).abs() < 1e-4, "{width}/{c}: {a} vs {b}");
            }
        }
    }
}

/// Loss of `net` on a batch, and (with `grads`) its gradient by the hand-written pass.
pub(super) fn loss(net: &Cnn, x: &Encoded, labels: &[u32], grads: Option<&mut [f32]>) -> f32 {
    let d = Dims::new(&net.shape);
    let mut w = Work::new(&d, x.len(), true);
    let mut win = vec![0.0; x.len() * d.used * d.c1];
    net.gather(x, 0..x.len(), d.used, &mut win);
    let idx: Vec<u32> = (0..x.len() as u32).collect();
    arrange(&win, &idx, &d, &mut w.x);
    net.forward_work(&mut w, x.len(), Parallelism::None);
    let l = softmax_cross_entropy(&w.logits, labels, d.classes, &mut w.dl);
    if let Some(g) = grads {
        net.backward_work(&mut w, g, Parallelism::None);
    }
    l
}

#[test]
fn backward_pass_matches_finite_differences() {
    let s = CnnShape::new(72, 4, 3).expect("shape");
    let mut net = Cnn::new(s, Activation::Tanh, 2).expect("net");
    // larger weights than the init, so every layer's gradient is well above rounding
    for p in &mut net.params {
        *p *= 3.0;
    }
    let x = encoded(3, 72, 1);
    let labels = [0, 2, 1];
    let mut g = vec![0.0; net.offsets.total];
    loss(&net, &x, &labels, Some(&mut g));
    let o = net.offsets;
    let segments = [
        ("w1", o.w1, o.w2),
        ("w2", o.w2, o.b2),
        ("b2", o.b2, o.w3),
        ("w3", o.w3, o.b3),
        ("b3", o.b3, o.w4),
        ("w4", o.w4, o.b4),
        ("b4", o.b4, o.w5),
        ("w5", o.w5, o.b5),
        ("b5", o.b5, o.total),
    ];
    let h = 1e-2f32;
    for (name, start, end) in segments {
        let len = end - start;
        // 40 parameters spread over the segment (coprime stride), or all of a short one
        let picks: Vec<usize> = (0..len.min(40)).map(|k| start + (k * 7919) % len).collect();
        let mut biggest = 0.0f32;
        for i in picks {
            let orig = net.params[i];
            net.params[i] = orig + h;
            let up = loss(&net, &x, &labels, None);
            net.params[i] = orig - h;
            let down = loss(&net, &x, &labels, None);
            net.params[i] = orig;
            let fd = (up - down) / (2.0 * h);
            biggest = biggest.max(g[i].abs());
            assert!(
                (fd - g[i]).abs() <= 2e-3 + 0.02 * g[i].abs(),
                "{name}[{}]: analytic {} vs finite difference {fd}",
                i - start,
                g[i]
            );
        }
        assert!(
            biggest > 1e-3,
            "{name}: gradients all near zero ({biggest})"
        );
    }
}

#[test]
fn same_seed_same_weights_and_training_learns_a_separable_task() {
    let s = CnnShape::new(40, 4, 2).expect("shape");
    let a = Cnn::new(s, Activation::Relu, 7).expect("net");
    let b = Cnn::new(s, Activation::Relu, 7).expect("net");
    let c = Cnn::new(s, Activation::Relu, 8).expect("net");
    assert_eq!(a.flat_weights().ok(), b.flat_weights().ok());
    assert_ne!(a.flat_weights().ok(), c.flat_weights().ok());
    // two classes: sign of the inputs
    let n = 40;
    let data: Vec<f32> = (0..n * 40)
        .map(|i| if (i / 40) % 2 == 0 { 1.0 } else { -1.0 } * (1.0 + (i % 7) as f32 * 0.1))
        .collect();
    let x = Encoded {
        width: 40,
        data,
        episodes: (0..n as u32).collect(),
    };
    let labels: Vec<u32> = (0..n as u32).map(|i| i % 2).collect();
    let cfg = TrainConfig {
        epochs: 30,
        batch_size: 10,
        shuffle: true,
        adam: AdamConfig::default(),
        until_loss: None,
    };
    for act in [Activation::Tanh, Activation::Relu] {
        let mut net = Cnn::new(s, act, 3).expect("net");
        let trace = net.train(&x, &labels, &cfg, 3, |_, _| {}).expect("train");
        assert!(trace[29] < trace[0] * 0.5, "{act:?}: {trace:?}");
        assert_eq!(net.predict(&x).expect("predict"), labels);
    }
}

#[test]
fn training_until_a_loss_ends_after_the_first_epoch_that_reaches_it() {
    let s = CnnShape::new(190, 19, 2).expect("shape");
    let x = encoded(40, 190, 0);
    let labels: Vec<u32> = (0..40).map(|i| u32::from(i >= 20)).collect();
    let run = |until_loss: Option<f32>| {
        let cfg = TrainConfig {
            epochs: 40,
            batch_size: 10,
            shuffle: true,
            until_loss,
            ..TrainConfig::default()
        };
        let mut net = Cnn::new(s, Activation::Tanh, 2).expect("net");
        let trace = net.train(&x, &labels, &cfg, 2, |_, _| {}).expect("train");
        (trace, net.flat_weights().expect("weights"))
    };
    let (full, _) = run(None);
    assert_eq!(full.len(), 40);
    // a target that epoch k (a new lowest loss, k >= 5) is the first to reach
    let k = (5..40)
        .find(|&k| full[..k].iter().all(|&l| l > full[k]))
        .expect("the loss falls");
    let (short, weights) = run(Some(full[k]));
    assert_eq!(
        short,
        full[..=k],
        "the early stop must be the full run's prefix"
    );
    let cfg_k = TrainConfig {
        epochs: k + 1,
        batch_size: 10,
        shuffle: true,
        ..TrainConfig::default()
    };
    let mut net = Cnn::new(s, Activation::Tanh, 2).expect("net");
    net.train(&x, &labels, &cfg_k, 2, |_, _| {}).expect("train");
    assert_eq!(net.flat_weights().expect("weights"), weights);
}

#[test]
fn one_thread_and_two_threads_train_to_the_same_bytes() {
    let s = CnnShape::new(190, 19, 2).expect("shape");
    let n = 100;
    let x = encoded(n, 190, 0);
    let labels: Vec<u32> = (0..n as u32).map(|i| u32::from(i >= 50)).collect();
    let cfg = TrainConfig {
        epochs: 3,
        ..TrainConfig::default()
    };
    let train = |threads: usize| {
        with_threads(threads, || {
            let mut net = Cnn::new(s, Activation::Tanh, 5).expect("net");
            net.train(&x, &labels, &cfg, 5, |_, _| {}).expect("train");
            let out = net.outputs(&x).expect("outputs");
            (net.flat_weights().expect("weights"), out)
        })
        .expect("pool")
    };
    assert_eq!(train(1), train(2));
}

#[test]
fn a_grown_head_keeps_the_embeddings_and_the_old_logits() {
    let net = Cnn::new(
        CnnShape::new(190, 19, 2).expect("shape"),
        Activation::Tanh,
        4,
    )
    .expect("net");
    let grown = net.with_one_more_class(9).expect("grown");
    assert_eq!(grown.shape.classes, 3);
    let x = encoded(5, 190, 3);
    let (a, b) = (net.outputs(&x).expect("a"), grown.outputs(&x).expect("b"));
    assert_eq!(a.embeddings, b.embeddings);
    for (old, new) in a.logits.chunks(2).zip(b.logits.chunks(3)) {
        assert_eq!(old, &new[..2]);
        // the new logit is the embedding times the new column plus its bias: a real value
        assert!(new[2].is_finite() && new[2] != 0.0);
    }
    // the new column comes from the seed alone
    let again = net.with_one_more_class(9).expect("again");
    assert_eq!(
        grown.flat_weights().expect("w"),
        again.flat_weights().expect("w")
    );
    let other = net.with_one_more_class(10).expect("other");
    assert_ne!(
        grown.flat_weights().expect("w"),
        other.flat_weights().expect("w")
    );
}

#[test]
fn pretext_classes_are_hidden_from_the_outputs_and_dropped_by_a_new_class() {
    // one real class and three pretext classes
    let full = Cnn::new(
        CnnShape::new(190, 19, 4).expect("shape"),
        Activation::Tanh,
        4,
    )
    .expect("net");
    let x = encoded(5, 190, 3);
    let all = full.outputs(&x).expect("all");
    let net = Cnn::new(full.shape, Activation::Tanh, 4)
        .expect("net")
        .with_pretext(3)
        .expect("pretext");
    assert_eq!(net.real_classes(), 1);
    let one = net.outputs(&x).expect("one");
    assert_eq!(one.embeddings, all.embeddings);
    assert_eq!(
        one.logits.len(),
        5,
        "one logit an episode: the real class's"
    );
    for (a, l) in all.logits.chunks(4).zip(&one.logits) {
        assert_eq!(a[0], *l);
    }
    assert_eq!(net.predict(&x).expect("predict"), [0; 5]);
    // a second real class: the real column kept, the pretext ones gone, one fresh column
    let grown = net.with_one_more_class(9).expect("grown");
    assert_eq!((grown.shape.classes, grown.pretext()), (2, 0));
    let two = grown.outputs(&x).expect("two");
    assert_eq!(two.embeddings, all.embeddings);
    for (a, g) in all.logits.chunks(4).zip(two.logits.chunks(2)) {
        assert_eq!(a[0], g[0]);
        assert!(g[1].is_finite() && g[1] != a[1]);
    }
    // a head of pretext classes only has no real class
    let bad = Cnn::new(full.shape, Activation::Tanh, 4).expect("net");
    assert!(bad.with_pretext(4).is_err());
}
