//! Appendix E's network as plain tensors: parameters, their initialisation, and the forward
//! pass shared by the actors' inference and the learner's training.

use burn::tensor::{Device, Tensor, TensorData, activation::relu};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{
    Head, PolicyConfig,
    attention::bahdanau,
    attention_kernel::ChunkIndex,
    gru::Gru,
    gru_kernel::Resets,
    torso::{self, Torso},
};

/// Scale of the policy logits' initial weights: near-uniform initial action distribution,
/// as in OpenAI baselines' policy head.
const POLICY_HEAD_SCALE: f32 = 0.01;

/// A dense layer `x·w + b` with `w` `[in, out]`, `b` `[1, out]`.
#[derive(Clone, Debug)]
pub(crate) struct Linear {
    pub w: Tensor<2>,
    pub b: Tensor<2>,
}

impl Linear {
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.w.clone()) + self.b.clone()
    }
}

/// The parameters of the trajectory-conditioned policy.
#[derive(Clone, Debug)]
pub(crate) struct Net {
    /// Embedding features → 64 units (ReLU), shared by demo and agent embeddings: both come
    /// from the same embedding space, and attention compares them.
    pub embed: Linear,
    pub demo_gru: Gru,
    pub agent_gru: Gru,
    /// W1 `[H, H]`: projects demo states into attention keys.
    pub att_keys: Tensor<2>,
    /// W2 `[H, H]` and b `[1, H]`: project the agent state into the query.
    pub att_query: Linear,
    /// v `[H, 1]`.
    pub att_v: Tensor<2>,
    /// `[c_t, h_t]` → policy logits and value in one product, `[2H, A + 1]`; the value is the
    /// last column.
    pub head: Linear,
    /// A Gaussian head's log standard deviations `[1, D]`; `None` for a categorical head.
    pub log_std: Option<Tensor<2>>,
    /// The convolutional features of o_t, for a pixel policy; their 512 columns follow
    /// `[c_t, h_t]` in the head's input.
    pub torso: Option<Torso>,
}

/// Which optional parts a parameter list holds, so it can be split back into a [`Net`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    log_std: bool,
    torso: bool,
}

impl Layout {
    pub fn of(c: &PolicyConfig) -> Layout {
        Layout {
            log_std: matches!(c.head, Head::Gaussian { .. }),
            torso: c.observation.is_some(),
        }
    }
}

/// How a parameter tensor is initialised.
#[derive(Clone, Copy, Debug)]
enum Init {
    Zeros,
    /// Glorot/Xavier uniform over column blocks of `block` columns each (one block per GRU
    /// gate), times `scale`.
    Xavier {
        block: usize,
        scale: f32,
    },
    /// The head: Xavier scaled by [`POLICY_HEAD_SCALE`] for the logits and by 1 for the value.
    Head {
        n_policy: usize,
    },
    /// Glorot uniform from the fan-in + fan-out given, times √2 for the ReLU that follows
    /// (the gain baselines gives its convolutional torso).
    Relu {
        fan: usize,
    },
}

/// Name, shape and initialisation of every parameter, in storage order: Appendix E's
/// network, a Gaussian head's log-std, then the torso of a pixel policy.
fn specs(c: &PolicyConfig) -> Vec<(&'static str, [usize; 2], Init)> {
    let (f, e, h, a) = (c.feature_dim, c.embed, c.hidden, c.n_actions());
    let head_in = 2 * h + c.observation.map_or(0, |_| torso::FEATURES);
    let x = |block| Init::Xavier { block, scale: 1.0 };
    let mut specs = vec![
        ("embed.w", [f, e], x(e)),
        ("embed.b", [1, e], Init::Zeros),
        ("demo_gru.wx", [e, 3 * h], x(h)),
        ("demo_gru.bx", [1, 3 * h], Init::Zeros),
        ("demo_gru.wh", [h, 3 * h], x(h)),
        ("demo_gru.bh", [1, 3 * h], Init::Zeros),
        ("agent_gru.wx", [e, 3 * h], x(h)),
        ("agent_gru.bx", [1, 3 * h], Init::Zeros),
        ("agent_gru.wh", [h, 3 * h], x(h)),
        ("agent_gru.bh", [1, 3 * h], Init::Zeros),
        ("att.w1", [h, h], x(h)),
        ("att.w2", [h, h], x(h)),
        ("att.b", [1, h], Init::Zeros),
        ("att.v", [h, 1], x(1)),
        ("head.w", [head_in, a + 1], Init::Head { n_policy: a }),
        ("head.b", [1, a + 1], Init::Zeros),
    ];
    if let Head::Gaussian { dims } = c.head {
        // σ = 1 at first, as baselines starts its continuous policies.
        specs.push(("head.log_std", [1, dims], Init::Zeros));
    }
    if let Some(o) = c.observation {
        specs.extend(torso::specs(&o).into_iter().map(|(name, shape, fan)| {
            (
                name,
                shape,
                fan.map_or(Init::Zeros, |fan| Init::Relu { fan }),
            )
        }));
    }
    specs
}

/// The shapes of all parameters in storage order.
pub(crate) fn shapes(c: &PolicyConfig) -> Vec<[usize; 2]> {
    specs(c).into_iter().map(|(_, s, _)| s).collect()
}

/// Names of all parameters in storage order (for error messages).
pub(crate) fn names(c: &PolicyConfig) -> Vec<&'static str> {
    specs(c).into_iter().map(|(n, _, _)| n).collect()
}

/// Initial parameter values from `seed` alone: the same seed gives the same bits whatever
/// burn's own random state is.
pub(crate) fn init_values(c: &PolicyConfig, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    specs(c)
        .into_iter()
        .map(|(_, [rows, cols], init)| {
            let mut v = vec![0.0f32; rows * cols];
            let xavier = |fan_out: usize| (6.0 / (rows + fan_out) as f32).sqrt();
            for (i, slot) in v.iter_mut().enumerate() {
                let col = i % cols;
                let limit = match init {
                    Init::Zeros => continue,
                    Init::Xavier { block, scale } => xavier(block) * scale,
                    Init::Head { n_policy } if col < n_policy => {
                        xavier(n_policy) * POLICY_HEAD_SCALE
                    }
                    Init::Head { .. } => xavier(1),
                    Init::Relu { fan } => std::f32::consts::SQRT_2 * (6.0 / fan as f32).sqrt(),
                };
                *slot = rng.random_range(-limit..limit);
            }
            v
        })
        .collect()
}

/// Per-position encoding of n demo chunks, one per distinct chunk: the demo GRU states and
/// their attention keys, position-major (position i of chunk j at i·n + j) as the demo GRU
/// produces them. Rows name the chunk they read with a [`ChunkIndex`]; attention reads it in
/// place, so no per-row copy is made.
#[derive(Clone, Debug)]
pub(crate) struct DemoEncoding {
    /// h^g_i, `[L, n, H]`.
    pub values: Tensor<3>,
    /// W1·h^g_i, `[L, n, H]`.
    pub keys: Tensor<3>,
}

impl Net {
    /// Which optional parts this network has.
    pub fn layout(&self) -> Layout {
        Layout {
            log_std: self.log_std.is_some(),
            torso: self.torso.is_some(),
        }
    }

    /// Builds the network from tensors in storage order: the 16 of Appendix E's network,
    /// then a Gaussian head's log standard deviations and a pixel policy's 8 torso tensors
    /// where `layout` has them.
    pub fn from_tensors(layout: Layout, mut t: Vec<Tensor<2>>) -> Net {
        let expected = 16 + usize::from(layout.log_std) + 8 * usize::from(layout.torso);
        assert_eq!(t.len(), expected, "parameter count");
        let torso = layout.torso.then(|| {
            let parts: [Tensor<2>; 8] = t.split_off(t.len() - 8).try_into().expect("8 split off");
            Torso::from_tensors(parts)
        });
        let log_std = layout.log_std.then(|| t.pop().expect("counted"));
        let mut next = {
            t.reverse();
            move || t.pop().expect("parameter count checked")
        };
        let mut linear = || Linear {
            w: next(),
            b: next(),
        };
        let embed = linear();
        let mut gru = || {
            let (wx, bx, wh, bh) = (next(), next(), next(), next());
            Gru { wx, bx, wh, bh }
        };
        let demo_gru = gru();
        let agent_gru = gru();
        let att_keys = next();
        let att_query = Linear {
            w: next(),
            b: next(),
        };
        let att_v = next();
        let head = Linear {
            w: next(),
            b: next(),
        };
        Net {
            embed,
            demo_gru,
            agent_gru,
            att_keys,
            att_query,
            att_v,
            head,
            log_std,
            torso,
        }
    }

    /// The tensors in storage order (cheap handles, not copies).
    pub fn tensors(&self) -> Vec<Tensor<2>> {
        let g = |g: &Gru| [g.wx.clone(), g.bx.clone(), g.wh.clone(), g.bh.clone()];
        let mut v = vec![self.embed.w.clone(), self.embed.b.clone()];
        v.extend(g(&self.demo_gru));
        v.extend(g(&self.agent_gru));
        v.extend([
            self.att_keys.clone(),
            self.att_query.w.clone(),
            self.att_query.b.clone(),
            self.att_v.clone(),
            self.head.w.clone(),
            self.head.b.clone(),
        ]);
        v.extend(self.log_std.clone());
        v.extend(self.torso.iter().flat_map(Torso::tensors));
        v
    }

    /// Builds the network on `device` from host values in storage order.
    pub fn from_values(c: &PolicyConfig, values: Vec<Vec<f32>>, device: &Device) -> Net {
        let tensors = shapes(c)
            .into_iter()
            .zip(values)
            .map(|(shape, v)| Tensor::from_data(TensorData::new(v, shape), device))
            .collect();
        Net::from_tensors(Layout::of(c), tensors)
    }

    /// Host copies of all parameters in storage order.
    pub fn values(&self) -> Vec<Vec<f32>> {
        self.tensors().into_iter().map(to_vec).collect()
    }

    /// The same parameters on `device`.
    pub fn to_device(&self, device: &Device) -> Net {
        Net::from_tensors(
            self.layout(),
            self.tensors()
                .into_iter()
                .map(|t| t.to_device(device))
                .collect(),
        )
    }

    /// The same parameters as gradient-tracked leaves on the autodiff backend.
    pub fn to_autodiff_leaves(&self) -> Net {
        Net::from_tensors(
            self.layout(),
            self.tensors()
                .into_iter()
                .map(|t| t.autodiff().require_grad())
                .collect(),
        )
    }

    /// The embedding layer, with its ReLU.
    fn embed(&self, x: Tensor<2>) -> Tensor<2> {
        relu(self.embed.forward(x))
    }

    /// Runs the demo GRU over n chunks of `len` positions given position-major: row i·n + j
    /// of `x` `[len·n, F]` holds position i of chunk j; padding rows are zero vectors, encoded
    /// like any other input.
    pub fn encode_demo(&self, x: Tensor<2>, len: usize) -> DemoEncoding {
        let n = x.dims()[0] / len;
        let hidden = self.demo_gru.wh.dims()[0];
        let gx = self.demo_gru.input_gates(self.embed(x));
        let h0 = Tensor::<2>::zeros([n, hidden], &gx.device());
        let states = self.demo_gru.sequence(gx, h0, &Resets::none(len));
        let keys = states.clone().matmul(self.att_keys.clone());
        DemoEncoding {
            values: states.reshape([len, n, hidden]),
            keys: keys.reshape([len, n, hidden]),
        }
    }

    /// Appendix E's output from agent states `h` `[rows, H]`, row r reading chunk `chunks[r]`
    /// of `demo` and, for a pixel policy, observation r of `pixels` `[rows, C, H, W]`:
    /// `[rows, A + 1]`, logits then value, from `[c_t, h_t]` and the torso's features.
    pub fn head(
        &self,
        demo: &DemoEncoding,
        chunks: &ChunkIndex,
        h: Tensor<2>,
        pixels: Option<Tensor<4>>,
    ) -> Tensor<2> {
        let query = self.att_query.forward(h.clone());
        let (context, _) = bahdanau(
            demo.keys.clone(),
            demo.values.clone(),
            chunks,
            query,
            self.att_v.clone(),
        );
        let mut inputs = vec![context, h];
        match (&self.torso, pixels) {
            (Some(torso), Some(pixels)) => inputs.push(torso.forward(pixels)),
            (None, None) => {}
            (Some(_), None) => panic!("a pixel policy needs the observations"),
            (None, Some(_)) => panic!("observations given to a policy without a torso"),
        }
        self.head.forward(Tensor::cat(inputs, 1))
    }

    /// One actor step: the agent GRU advances from `h` `[k, H]` on features `x` `[k, F]`,
    /// then the head reads the new state (and env j's observation in `pixels`, for a pixel
    /// policy), env j attending over chunk j of `demo`. Returns (`[k, A + 1]`, new state).
    pub fn step(
        &self,
        demo: &DemoEncoding,
        h: Tensor<2>,
        x: Tensor<2>,
        pixels: Option<Tensor<4>>,
    ) -> (Tensor<2>, Tensor<2>) {
        let gx = self.agent_gru.input_gates(self.embed(x));
        let h = self.agent_gru.sequence(gx, h, &Resets::none(1));
        let chunks = ChunkIndex::identity(h.dims()[0]);
        (self.head(demo, &chunks, h.clone(), pixels), h)
    }

    /// The learner's view of `t` steps of `b` sequences: `x` `[t·b, F]` holds the features
    /// time-major (row t·b + j), `keep` the state resets before each step; row r reads chunk
    /// `chunks[r]` of `demo` and, for a pixel policy, observation r of `pixels`. Returns
    /// `[t·b, A + 1]`, time-major.
    pub fn sequence(
        &self,
        demo: &DemoEncoding,
        chunks: &ChunkIndex,
        h0: Tensor<2>,
        x: Tensor<2>,
        keep: &Resets,
        pixels: Option<Tensor<4>>,
    ) -> Tensor<2> {
        let gx = self.agent_gru.input_gates(self.embed(x));
        let h = self.agent_gru.sequence(gx, h0, keep);
        self.head(demo, chunks, h, pixels)
    }
}

/// A float tensor's contents on the host.
pub(crate) fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("policy tensors are f32")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_bits_other_seed_other_values() {
        let c = PolicyConfig::categorical(3, 5);
        let a = init_values(&c, 7);
        let b = init_values(&c, 7);
        let other = init_values(&c, 8);
        let bits = |v: &Vec<Vec<f32>>| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
        assert_ne!(bits(&a), bits(&other));
        for ((name, shape, _), v) in specs(&c).iter().zip(&a) {
            assert_eq!(v.len(), shape[0] * shape[1], "{name}");
            if name.ends_with(".b") || name.ends_with(".bx") || name.ends_with(".bh") {
                assert!(v.iter().all(|&x| x == 0.0), "{name} starts at zero");
            } else {
                assert!(v.iter().any(|&x| x != 0.0), "{name} is initialised");
            }
        }
        // The logits start near zero so the first policy is near uniform; the value does not.
        let head = &a[14];
        let cols = c.n_actions() + 1;
        let max_policy = head
            .iter()
            .enumerate()
            .filter(|(i, _)| i % cols < cols - 1)
            .map(|(_, x)| x.abs())
            .fold(0.0, f32::max);
        let max_value = head
            .iter()
            .enumerate()
            .filter(|(i, _)| i % cols == cols - 1)
            .map(|(_, x)| x.abs())
            .fold(0.0, f32::max);
        assert!(
            max_policy < 0.01 && max_value > 0.05,
            "{max_policy} {max_value}"
        );
    }
}
