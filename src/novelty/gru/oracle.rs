//! candle's autograd as the oracle of the GRU's hand-written passes: candle_nn's `GRU`
//! (torch's gate equations) and `Linear` head, from the same weights in torch's layout,
//! stepped over each episode's true length (a mask keeps a finished episode's state), must
//! give the same embeddings, the same loss and the same gradient of every parameter.
//! Tolerance as the CNN's: per tensor, every element within 1e-4 of the tensor's largest
//! magnitude in candle.

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::rnn::{GRUConfig, GRUState, RNN};
use candle_nn::{Module, VarBuilder};

use super::*;

const NAMES: [&str; 6] = [
    "weight_ih_l0",
    "bias_ih_l0",
    "weight_hh_l0",
    "bias_hh_l0",
    "head.weight",
    "head.bias",
];

/// Our parameters `p` (or a gradient in their layout) as torch-layout tensors: each
/// `[in, out]` matrix of ours transposed to torch's `[out, in]`.
fn torch_layout(net: &Gru, p: &[f32]) -> Vec<(Vec<f32>, Vec<usize>)> {
    let (l, c, k) = (net.layout, net.channels, net.classes);
    let t = |w: usize, rows: usize, cols: usize| -> Vec<f32> {
        (0..cols)
            .flat_map(|o| (0..rows).map(move |i| p[w + i * cols + o]))
            .collect()
    };
    vec![
        (t(l.wi, c, G), vec![G, c]),
        (p[l.bi..l.bi + G].to_vec(), vec![G]),
        (t(l.wh, H, G), vec![G, H]),
        (p[l.bh..l.bh + G].to_vec(), vec![G]),
        (t(l.wo, H, k), vec![k, H]),
        (p[l.bo..l.bo + k].to_vec(), vec![k]),
    ]
}

/// Episodes of `c` features whose true lengths are `lengths` (the rest padding, as
/// `encode` pads: the last attempt repeated).
fn episodes(lengths: &[usize], c: usize) -> Encoded {
    let mut data = Vec::new();
    for (e, &len) in lengths.iter().enumerate() {
        let row = |t: usize| -> Vec<f32> {
            (0..c)
                .map(|j| (((e * 31 + t * 7 + j * 3) * 7919) % 1000) as f32 / 400.0 - 1.25)
                .collect()
        };
        for t in 0..EPISODE_ROWS {
            data.extend(row(t.min(len - 1)));
        }
    }
    Encoded {
        width: EPISODE_ROWS * c,
        data,
        episodes: (0..lengths.len() as u32).collect(),
    }
}

/// candle's embeddings and mean cross-entropy of the torch-layout network `v`.
fn candle_pass(net: &Gru, v: &[Var], x: &Encoded, labels: &[u32]) -> (Tensor, Tensor) {
    let dev = Device::Cpu;
    let tensors: HashMap<String, Tensor> = NAMES
        .iter()
        .zip(v)
        .map(|(n, var)| ((*n).to_owned(), var.as_tensor().clone()))
        .collect();
    let vb = VarBuilder::from_tensors(tensors, DType::F32, &dev);
    let gru = candle_nn::rnn::gru(net.channels, H, GRUConfig::default(), vb).expect("gru");
    let head = candle_nn::Linear::new(v[4].as_tensor().clone(), Some(v[5].as_tensor().clone()));
    let n = x.len();
    let input = Tensor::from_slice(&x.data, (n, EPISODE_ROWS, net.channels), &dev).expect("x");
    let mut state = gru.zero_state(n).expect("zero");
    for t in 0..EPISODE_ROWS {
        let xt = input
            .narrow(1, t, 1)
            .and_then(|a| a.squeeze(1))
            .expect("xt");
        let next = gru.step(&xt, &state).expect("step");
        let mask: Vec<f32> = (0..n)
            .map(|e| f32::from(u8::from(t < true_length(x.row(e), net.channels))))
            .collect();
        let m = Tensor::from_vec(mask, (n, 1), &dev).expect("mask");
        let keep = m.affine(-1.0, 1.0).expect("1 - m");
        let h = (next.h.broadcast_mul(&m).expect("new")
            + state.h.broadcast_mul(&keep).expect("old"))
        .expect("h");
        state = GRUState { h };
    }
    let logits = head.forward(&state.h).expect("head");
    let targets = Tensor::from_slice(labels, n, &dev).expect("targets");
    let loss = candle_nn::loss::cross_entropy(&logits, &targets).expect("loss");
    (state.h, loss)
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().and_then(|f| f.to_vec1()).expect("values")
}

fn assert_close(ours: &[f32], theirs: &[f32], what: &str) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    let scale = theirs.iter().fold(0f32, |a, b| a.max(b.abs())).max(1e-6);
    for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            (a - b).abs() <= 1e-4 * scale,
            "{what}[{i}]: ours {a}, candle {b} (scale {scale})"
        );
    }
}

#[test]
fn forward_and_gradients_match_candles_gru_over_true_lengths() {
    let c = 5;
    let lengths = [10, 7, 3, 1, 10, 5];
    let x = episodes(&lengths, c);
    for (e, &len) in lengths.iter().enumerate() {
        assert_eq!(true_length(x.row(e), c), len, "episode {e}");
    }
    let labels = [0, 2, 1, 1, 0, 2];
    let net = Gru::new(c, 3, 11).expect("net");
    let vars: Vec<Var> = torch_layout(&net, &net.params)
        .into_iter()
        .map(|(v, s)| Var::from_slice(&v, s.as_slice(), &Device::Cpu).expect("var"))
        .collect();
    let (emb, loss) = candle_pass(&net, &vars, &x, &labels);
    let xs: Vec<&[f32]> = (0..x.len()).map(|i| x.row(i)).collect();
    let pass = net.forward(&xs);
    assert_close(&pass.h, &flat(&emb), "embeddings");
    let mut dl = vec![0.0; x.len() * 3];
    let ours = softmax_cross_entropy(&pass.logits, &labels, 3, &mut dl);
    let theirs: f32 = loss.to_scalar().expect("loss");
    assert!(
        (ours - theirs).abs() < 1e-5,
        "loss: ours {ours}, candle {theirs}"
    );
    let mut g = vec![0.0; net.layout.total];
    net.backward(&xs, &pass, &dl, &mut g);
    let grads = loss.backward().expect("backward");
    for ((name, var), (ours, _)) in NAMES.iter().zip(&vars).zip(torch_layout(&net, &g)) {
        let theirs = grads
            .get(var)
            .unwrap_or_else(|| panic!("no gradient of {name}"));
        assert_close(&ours, &flat(theirs), name);
    }
}

#[test]
fn training_learns_a_rule_of_the_sequence_and_repeats_from_its_seed() {
    // class 1: episodes whose last attempt is the first repeated (short ones); class 0: long
    let c = 4;
    let lengths: Vec<usize> = (0..200)
        .map(|i| if i % 2 == 0 { 10 } else { 2 + i % 3 })
        .collect();
    let x = episodes(&lengths, c);
    let labels: Vec<u32> = lengths.iter().map(|&n| u32::from(n < 10)).collect();
    let cfg = TrainConfig {
        epochs: 60,
        shuffle: true,
        ..TrainConfig::default()
    };
    let run = || {
        let mut net = Gru::new(c, 2, 3).expect("net");
        let trace = net.train(&x, &labels, &cfg, 9, |_, _| {}).expect("train");
        (net.flat_weights(), trace)
    };
    let (w, trace) = run();
    assert!(
        trace[0] > 0.5 && trace[59] < 0.1,
        "loss {} -> {}",
        trace[0],
        trace[59]
    );
    assert_eq!(run().0, w, "the same seed, the same weights");
    // a grown head keeps the embeddings and the old logits
    let mut net = Gru::new(c, 2, 3).expect("net");
    net.train(&x, &labels, &cfg, 9, |_, _| {}).expect("train");
    let grown = net.with_one_more_class(5).expect("grown");
    let (a, b) = (net.outputs(&x).expect("a"), grown.outputs(&x).expect("b"));
    assert_eq!(a.embeddings, b.embeddings);
    for (old, new) in a.logits.chunks(2).zip(b.logits.chunks(3)) {
        assert_eq!(old, &new[..2]);
    }
}
