//! The learner's side: the network on the autodiff backend, PPO + β·SL, Adam.

use std::collections::HashMap;

use burn::tensor::{Device, Int, Tensor, TensorData};

use crate::{
    Objectives, OpenedDevice, PolicyConfig, PolicyError, PpoHyper, PpoTargets, SequenceBatch,
    SilHyper, SilTargets, TrainStats,
    adam::Adam,
    backend,
    batch::shard_ranges,
    loss::{self, PpoInputs, SilInputs},
    network::{self, DemoEncoding, Net},
    weights::{self, CHECKPOINT_MAGIC, Reader, Writer},
};

mod prepared;
mod shard;

use prepared::*;
use shard::*;

/// The trainable policy and its optimiser.
pub struct Trainer {
    config: PolicyConfig,
    hyper: PpoHyper,
    device: Device,
    autodiff: Device,
    /// Parameters between steps, without autodiff: each step makes fresh leaves from them.
    net: Net,
    adam: Adam,
    /// Gradient shards per step, see [`Trainer::set_shards`].
    shards: usize,
    /// Self-imitation's hyper-parameters, see [`Trainer::set_sil`].
    sil: SilHyper,
}

impl Trainer {
    /// A freshly initialised trainer; its weights equal `Inference::new(config, seed)`'s.
    ///
    /// # Panics
    /// If `config` fails [`PolicyConfig::validate`].
    pub fn new(config: &PolicyConfig, seed: u64, hyper: PpoHyper) -> Self {
        if let Err(e) = config.validate() {
            panic!("{e}");
        }
        let device = backend::device();
        let net = Net::from_values(config, network::init_values(config, seed), &device);
        let adam = Adam::new(&net.tensors());
        Trainer {
            config: *config,
            hyper,
            autodiff: backend::autodiff_device(),
            device,
            net,
            adam,
            shards: 1,
            sil: SilHyper::default(),
        }
    }

    /// Moves the parameters and the optimiser state to `device`: the training steps run
    /// there from now on. Weights and checkpoints read back the same on any device.
    pub fn to_device(&mut self, device: &OpenedDevice) {
        if device.device == self.device {
            return;
        }
        let device = device.device.clone();
        let moved = |v: &[Tensor<2>]| v.iter().map(|t| t.clone().to_device(&device)).collect();
        self.net = self.net.to_device(&device);
        self.adam.m = moved(&self.adam.m);
        self.adam.v = moved(&self.adam.v);
        self.autodiff = device.clone().autodiff();
        self.device = device;
    }

    /// The network's configuration.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// The hyper-parameters in use.
    pub fn hyper(&self) -> &PpoHyper {
        &self.hyper
    }

    /// The hyper-parameters of the steps from here on (a run continued from a checkpoint
    /// takes its config's); the optimiser's moments and step count stay.
    pub fn set_hyper(&mut self, hyper: PpoHyper) {
        self.hyper = hyper;
    }

    /// Number of optimiser steps taken so far (restored from checkpoints).
    pub fn updates(&self) -> u64 {
        self.adam.steps
    }

    /// Splits every minibatch into `shards` parts by sequence, each part's loss and
    /// gradients computed on a thread of its own and the gradients summed in shard order.
    /// Results depend on the shard count (the order of float sums), never on the machine.
    pub fn set_shards(&mut self, shards: usize) {
        self.shards = shards.max(1);
    }

    /// Self-imitation's hyper-parameters, for steps with a SIL batch (they come from the
    /// run's config, not from checkpoints).
    pub fn set_sil(&mut self, sil: SilHyper) {
        self.sil = sil;
    }

    /// [`Trainer::step_with`] without self-imitation.
    pub fn step(
        &mut self,
        ppo: Option<(&SequenceBatch, &PpoTargets)>,
        sl: Option<&SequenceBatch>,
        beta: f32,
    ) -> TrainStats {
        self.step_with(Objectives {
            ppo,
            sl,
            beta,
            sil: None,
        })
    }

    /// One gradient step on L = L_PPO (Eq. 2, when `ppo` is given) + `beta`·L_SL (Eq. 3, when
    /// `sl` is given) + L_SIL (Oh et al. 2018, when `sil` is given), with ppo2's per-minibatch
    /// advantage normalisation, clipped value loss and entropy bonus (each step's surrogate
    /// weighted by `behaviour_weights` when given), global gradient-norm clipping and an Adam
    /// step. Masked steps contribute nothing. With no batch there is nothing to learn from:
    /// no step is taken and the stats are zero.
    ///
    /// # Panics
    /// If a batch's vectors do not match its `b`, `t` and the configuration, or a real step's
    /// action is out of range.
    pub fn step_with(&mut self, objectives: Objectives) -> TrainStats {
        let Some((mut stats, grads)) = self.gradients(objectives) else {
            return TrainStats::default();
        };
        let hyper = &self.hyper;
        let norm = Adam::global_norm(&grads);
        stats.grad_norm = norm;
        let scale = if norm.is_finite() && norm > hyper.max_grad_norm {
            hyper.max_grad_norm / norm
        } else {
            1.0
        };
        let params = self.net.tensors();
        self.net = Net::from_tensors(
            self.net.layout(),
            self.adam.step(params, grads, hyper.lr, scale),
        );
        stats
    }

    /// [`Trainer::step_with`]'s statistics (all but the gradient norm) and the loss's
    /// gradients in storage order, summed over the shards, without the optimiser step;
    /// `None` with no batch.
    fn gradients(&self, objectives: Objectives) -> Option<(TrainStats, Vec<Tensor<2>>)> {
        let Objectives { ppo, sl, beta, sil } = objectives;
        if ppo.is_none() && sl.is_none() && sil.is_none() {
            return None;
        }
        let c = self.config;
        let count = |b: &SequenceBatch| b.mask.iter().sum::<f32>().max(1.0);
        let ppo = ppo.map(|(batch, targets)| {
            batch.check(&c);
            targets.check(batch.b * batch.t);
            let padded_zero: Vec<f32> = targets
                .advantages
                .iter()
                .zip(&batch.mask)
                .map(|(&a, &m)| if m == 0.0 { 0.0 } else { a })
                .collect();
            let mut advantages = normalise_advantages(&padded_zero, &batch.mask);
            // Decoupled PPO: the surrogate max(−Â·ρ, −Â·clip(ρ)) is linear in Â, so weighting
            // each step by π_prox/π_behav is weighting its normalised advantage.
            for (a, w) in advantages.iter_mut().zip(&targets.behaviour_weights) {
                *a *= w;
            }
            let targets = PpoTargets {
                advantages,
                ..targets.clone()
            };
            (batch, targets)
        });
        let counts = Counts {
            ppo: ppo.as_ref().map_or(1.0, |(b, _)| count(b)),
            sl: sl.map_or(1.0, count),
        };
        let ppo_ranges = ppo
            .as_ref()
            .map_or(Vec::new(), |(b, _)| shard_ranges(b.b, self.shards));
        let sl_ranges = sl.map_or(Vec::new(), |b| shard_ranges(b.b, self.shards));
        let sil_ranges = sil.map_or(Vec::new(), |(b, t)| {
            b.check(&c);
            t.check(b.b * b.t);
            shard_ranges(b.b, self.shards)
        });
        let n_shards = ppo_ranges.len().max(sl_ranges.len()).max(sil_ranges.len());
        let shards: Vec<Shard> = (0..n_shards)
            .map(|i| Shard {
                ppo: ppo
                    .as_ref()
                    .zip(ppo_ranges.get(i))
                    .map(|((b, t), r)| (b.sequences(r.clone()), t.sequences(r.clone(), b.t))),
                sl: sl
                    .zip(sl_ranges.get(i))
                    .map(|(b, r)| b.sequences(r.clone())),
                sil: sil
                    .zip(sil_ranges.get(i))
                    .map(|((b, t), r)| (b.sequences(r.clone()), t.sequences(r.clone(), b.t))),
            })
            .collect();

        let (net, hyper) = (&self.net, &self.hyper);
        let settings = StepSettings {
            config: &c,
            hyper,
            sil: &self.sil,
            device: &self.autodiff,
            counts,
            beta,
        };
        let outputs: Vec<ShardOutput> = std::thread::scope(|scope| {
            let mut shards = shards.into_iter();
            let first = shards.next().expect("a batch was given");
            let others: Vec<_> = shards
                .map(|shard| {
                    let net = net.clone();
                    scope.spawn(move || shard_step(&net, settings, &shard))
                })
                .collect();
            let mut outputs = vec![shard_step(net, settings, &first)];
            outputs.extend(
                others
                    .into_iter()
                    .map(|h| h.join().expect("a gradient shard panicked")),
            );
            outputs
        });

        let mut stats = TrainStats::default();
        let mut grads: Option<Vec<Tensor<2>>> = None;
        let (mut kl, mut clipped) = (0.0f32, 0.0f32);
        for out in outputs {
            stats.policy_loss += out.policy_loss;
            stats.value_loss += out.value_loss;
            stats.entropy += out.entropy;
            stats.sl_loss += out.sl_loss;
            stats.sl_accuracy += out.sl_accuracy;
            stats.sil_policy_loss += out.sil_policy_loss;
            stats.sil_value_loss += out.sil_value_loss;
            kl += out.kl_sum;
            clipped += out.clipped;
            grads = Some(match grads {
                None => out.grads,
                Some(sum) => sum.into_iter().zip(out.grads).map(|(a, b)| a + b).collect(),
            });
        }
        stats.approx_kl = kl / counts.ppo;
        stats.clip_fraction = clipped / counts.ppo;
        Some((stats, grads.expect("at least one shard")))
    }

    /// [`Trainer::gradients`] as host values, for comparing devices.
    #[cfg(all(test, feature = "wgpu"))]
    pub(crate) fn gradient_values(&self, objectives: Objectives) -> (TrainStats, Vec<Vec<f32>>) {
        let (stats, grads) = self.gradients(objectives).expect("a batch");
        (stats, grads.into_iter().map(network::to_vec).collect())
    }

    /// The head's policy outputs (B × T × A: logits, or a Gaussian's means) and values
    /// (B × T) for a batch, batch-major, without a gradient step.
    ///
    /// # Panics
    /// As [`Trainer::step`], for a malformed batch.
    pub fn evaluate(&self, batch: &SequenceBatch) -> (Vec<f32>, Vec<f32>) {
        let c = &self.config;
        let p = prepare(&self.net, c, batch, &self.device);
        let raw = network::to_vec(forward(&self.net, c, &p).raw);
        let a = c.n_actions();
        let n = p.b * p.t;
        let mut logits = vec![0.0f32; n * a];
        let mut values = vec![0.0f32; n];
        for (row, out) in raw.chunks_exact(a + 1).enumerate() {
            let i = p.batch_index(row);
            logits[i * a..(i + 1) * a].copy_from_slice(&out[..a]);
            values[i] = out[a];
        }
        (logits, values)
    }

    /// A Gaussian head's log standard deviations (`None` for a categorical head).
    pub fn log_std(&self) -> Option<Vec<f32>> {
        self.net.log_std.clone().map(network::to_vec)
    }

    /// Weights for the actors, read by [`crate::Inference::from_weights`] and
    /// [`crate::Inference::load_weights`].
    pub fn weights(&self) -> Vec<u8> {
        weights::encode_weights(&self.config, &self.net.values())
    }

    /// Model, optimiser state and hyper-parameters, read by [`Trainer::from_checkpoint`].
    pub fn checkpoint(&self) -> Vec<u8> {
        let weights = self.weights();
        let shapes = network::shapes(&self.config);
        let moments = |v: &[Tensor<2>]| v.iter().cloned().map(network::to_vec).collect::<Vec<_>>();
        let mut w = Writer::with_header(CHECKPOINT_MAGIC, 3 * weights.len());
        let h = &self.hyper;
        w.f64(h.lr);
        w.f32(h.clip);
        w.f32(h.value_coef);
        w.f32(h.entropy_coef);
        w.f32(h.max_grad_norm);
        w.u64(self.adam.steps);
        w.u64(weights.len() as u64);
        w.bytes.extend_from_slice(&weights);
        w.tensors(&shapes, &moments(&self.adam.m));
        w.tensors(&shapes, &moments(&self.adam.v));
        w.finish()
    }

    /// A trainer restored from [`Trainer::checkpoint`]: it continues exactly where the
    /// original was.
    pub fn from_checkpoint(bytes: &[u8]) -> Result<Self, PolicyError> {
        let mut r = Reader::open(bytes, CHECKPOINT_MAGIC, "checkpoint")?;
        let hyper = PpoHyper {
            lr: r.f64("hyper-parameters")?,
            clip: r.f32("hyper-parameters")?,
            value_coef: r.f32("hyper-parameters")?,
            entropy_coef: r.f32("hyper-parameters")?,
            max_grad_norm: r.f32("hyper-parameters")?,
        };
        let finite = [
            hyper.lr as f32,
            hyper.clip,
            hyper.value_coef,
            hyper.entropy_coef,
            hyper.max_grad_norm,
        ];
        if !finite.iter().all(|x| x.is_finite()) {
            return Err(PolicyError::Corrupt("non-finite hyper-parameter".into()));
        }
        let steps = r.u64("optimiser step count")?;
        let len = r.u64("weights length")?;
        let len = usize::try_from(len).map_err(|_| PolicyError::Truncated { what: "weights" })?;
        let (config, values) = weights::decode_weights(r.bytes(len, "weights")?)?;
        let m = r.tensors(&config, "optimiser first moments")?;
        let v = r.tensors(&config, "optimiser second moments")?;
        r.finish()?;
        let device = backend::device();
        let net = Net::from_values(&config, values, &device);
        let adam = Adam {
            m: Net::from_values(&config, m, &device).tensors(),
            v: Net::from_values(&config, v, &device).tensors(),
            steps,
        };
        Ok(Trainer {
            config,
            hyper,
            autodiff: backend::autodiff_device(),
            device,
            net,
            adam,
            shards: 1,
            sil: SilHyper::default(),
        })
    }
}
