//! The actors' side: forward passes without autodiff.

use burn::tensor::{Device, Tensor, TensorData};

use crate::{
    OpenedDevice, PolicyConfig, PolicyError, backend,
    network::{self, DemoEncoding, Net},
    torso, weights,
};

/// What one agent step returns for K environments.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOutput {
    /// The head's policy outputs, K × A (row-major, one row per environment): logits, or a
    /// Gaussian head's means (its log-std is [`Inference::log_std`]).
    pub policy: Vec<f32>,
    /// Value estimates, K.
    pub values: Vec<f32>,
    /// The agent GRU state after this step, K × hidden: pass it back in at the next step
    /// (or zeros after a reset).
    pub h: Vec<f32>,
}

/// The policy for acting: batched inference on the plain (non-autodiff) backend.
pub struct Inference {
    config: PolicyConfig,
    device: Device,
    net: Net,
    /// Host copy of a Gaussian head's log-std, read at every step.
    log_std: Option<Vec<f32>>,
}

impl Inference {
    /// A freshly initialised policy; the same `config` and `seed` give bit-identical weights
    /// (the same as [`crate::Trainer::new`] with that seed).
    ///
    /// # Panics
    /// If `config` fails [`PolicyConfig::validate`].
    pub fn new(config: &PolicyConfig, seed: u64) -> Self {
        if let Err(e) = config.validate() {
            panic!("{e}");
        }
        let device = backend::device();
        let net = Net::from_values(config, network::init_values(config, seed), &device);
        Inference::with_net(*config, device, net)
    }

    fn with_net(config: PolicyConfig, device: Device, net: Net) -> Self {
        Inference {
            log_std: net.log_std.clone().map(network::to_vec),
            config,
            device,
            net,
        }
    }

    /// A policy from weights written by [`crate::Trainer::weights`]; checks magic, version,
    /// shapes and checksum.
    pub fn from_weights(bytes: &[u8]) -> Result<Self, PolicyError> {
        let (config, values) = weights::decode_weights(bytes)?;
        let device = backend::device();
        let net = Net::from_values(&config, values, &device);
        Ok(Inference::with_net(config, device, net))
    }

    /// Replaces the weights with newer ones of the same configuration; on error the engine
    /// keeps its current weights.
    pub fn load_weights(&mut self, bytes: &[u8]) -> Result<(), PolicyError> {
        let (config, values) = weights::decode_weights(bytes)?;
        if config != self.config {
            return Err(PolicyError::ConfigMismatch {
                expected: Box::new(self.config),
                found: Box::new(config),
            });
        }
        let net = Net::from_values(&config, values, &self.device);
        *self = Inference::with_net(config, self.device.clone(), net);
        Ok(())
    }

    /// Moves the weights to `device`: the steps compute there from now on (one upload of the
    /// inputs and one read-back of the outputs per step). The actors infer on the CPU;
    /// `cargo bench -p policy` measures the step on a device.
    pub fn to_device(&mut self, device: &OpenedDevice) {
        if device.device == self.device {
            return;
        }
        self.net = self.net.to_device(&device.device);
        self.device = device.device.clone();
    }

    /// The network's configuration.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// A Gaussian head's log standard deviations, one per component (`None` for a
    /// categorical head).
    pub fn log_std(&self) -> Option<&[f32]> {
        self.log_std.as_deref()
    }

    /// Runs the demo GRU over `n` chunks. `chunk_features` is n × demo_len × F, chunk-major,
    /// with zero rows where a chunk is padded. Returns n × [`PolicyConfig::demo_encoding_len`]
    /// floats: per chunk, demo_len × hidden GRU states h^g_i followed by demo_len × hidden
    /// attention keys W1·h^g_i. Callers keep one chunk's slice per env and pass them to
    /// [`Inference::step`] until the env switches chunk.
    ///
    /// # Panics
    /// If `chunk_features.len() != n × demo_len × F`.
    pub fn encode_demo(&self, chunk_features: &[f32], n: usize) -> Vec<f32> {
        let c = &self.config;
        let (l, f) = (c.demo_len, c.feature_dim);
        assert_eq!(
            chunk_features.len(),
            n * l * f,
            "encode_demo: chunk_features must be n × demo_len × feature_dim"
        );
        // Position-major (row i·n + j), as the GRU walks positions.
        let mut rows = Vec::with_capacity(n * l * f);
        for i in 0..l {
            for j in 0..n {
                rows.extend_from_slice(&chunk_features[(j * l + i) * f..(j * l + i + 1) * f]);
            }
        }
        let x = Tensor::<2>::from_data(TensorData::new(rows, [l * n, f]), &self.device);
        let enc = self.net.encode_demo(x, l);
        let chunk_major = |t: Tensor<3>| t.swap_dims(0, 1);
        network::to_vec(Tensor::cat(
            vec![chunk_major(enc.values), chunk_major(enc.keys)],
            1,
        ))
    }

    /// One agent step for `k` envs. `demo` is k demo encodings from
    /// [`Inference::encode_demo`] (k × demo_encoding_len), `h` the agent GRU state before this
    /// step (k × hidden; zeros after a reset), `x` the features of e_t (k × F).
    ///
    /// # Panics
    /// If a slice's length does not match `k` and the configuration.
    pub fn step(&self, demo: &[f32], h: &[f32], x: &[f32], k: usize) -> StepOutput {
        let mut out = StepOutput::default();
        self.step_into(demo, h, x, k, &mut out);
        out
    }

    /// [`Inference::step`] writing into `out`, whose vectors are reused across calls. Copy
    /// `out.h` into your own state buffer before the next call (`h.clone_from(&out.h)`).
    ///
    /// # Panics
    /// As [`Inference::step`], and for a pixel policy (use [`Inference::step_frames_into`]).
    pub fn step_into(&self, demo: &[f32], h: &[f32], x: &[f32], k: usize, out: &mut StepOutput) {
        self.step_frames_into(demo, h, x, &[], k, out);
    }

    /// [`Inference::step_into`] for a policy with or without observation: `frames` holds
    /// env j's stacked o_t at j × [`crate::Observation::len`] (8-bit grey, oldest frame
    /// first) for a pixel policy, nothing otherwise.
    ///
    /// # Panics
    /// If a slice's length does not match `k` and the configuration.
    pub fn step_frames_into(
        &self,
        demo: &[f32],
        h: &[f32],
        x: &[f32],
        frames: &[u8],
        k: usize,
        out: &mut StepOutput,
    ) {
        let c = &self.config;
        let (l, hid, a) = (c.demo_len, c.hidden, c.n_actions());
        assert_eq!(
            demo.len(),
            k * c.demo_encoding_len(),
            "step: demo must be k × demo_encoding_len"
        );
        assert_eq!(h.len(), k * hid, "step: h must be k × hidden");
        assert_eq!(
            x.len(),
            k * c.feature_dim,
            "step: x must be k × feature_dim"
        );
        // Env j's chunk as chunk j of a position-major encoding (position i at i·k + j).
        let half = l * hid;
        let (mut values, mut keys) = (Vec::with_capacity(k * half), Vec::with_capacity(k * half));
        for i in 0..l {
            for enc in demo.chunks_exact(2 * half) {
                values.extend_from_slice(&enc[i * hid..(i + 1) * hid]);
                keys.extend_from_slice(&enc[half + i * hid..half + (i + 1) * hid]);
            }
        }
        let enc = DemoEncoding {
            values: Tensor::<3>::from_data(TensorData::new(values, [l, k, hid]), &self.device),
            keys: Tensor::<3>::from_data(TensorData::new(keys, [l, k, hid]), &self.device),
        };
        let h = Tensor::<2>::from_data(TensorData::new(h.to_vec(), [k, hid]), &self.device);
        let x = Tensor::<2>::from_data(
            TensorData::new(x.to_vec(), [k, c.feature_dim]),
            &self.device,
        );
        let pixels = match c.observation {
            Some(o) => Some(torso::pixels(frames, k, &o, &self.device)),
            None => {
                assert!(
                    frames.is_empty(),
                    "step: frames given to a policy without observation"
                );
                None
            }
        };
        let (head, h) = self.net.step(&enc, h, x, pixels);
        // One read-back for everything the actor needs.
        let all = network::to_vec(Tensor::cat(vec![head, h], 1));
        let width = a + 1 + hid;
        out.policy.clear();
        out.values.clear();
        out.h.clear();
        for row in all.chunks_exact(width) {
            out.policy.extend_from_slice(&row[..a]);
            out.values.push(row[a]);
            out.h.extend_from_slice(&row[a + 1..]);
        }
    }
}
