//! The learner's side: the network on the autodiff backend, PPO + β·SL, Adam.

use std::collections::HashMap;

use burn::tensor::{Device, Int, Tensor, TensorData, activation::log_softmax};

use crate::{
    Objectives, PolicyConfig, PolicyError, PpoHyper, PpoTargets, SequenceBatch, SilHyper,
    SilTargets, TrainStats,
    adam::Adam,
    backend,
    batch::shard_ranges,
    loss::{self, PpoInputs, SilInputs},
    network::{self, DemoEncoding, Net},
    weights::{self, CHECKPOINT_MAGIC, Reader, Writer},
};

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

/// A [`SequenceBatch`] as tensors, time-major (row t·B + b), with each distinct demo chunk
/// encoded once.
struct Prepared {
    b: usize,
    t: usize,
    /// Features per step, `[B, F]` each.
    xs: Vec<Tensor<2>>,
    h0: Tensor<2>,
    keep: Vec<Option<Tensor<2>>>,
    demo: DemoEncoding,
    /// `[n, 1]`; padding rows hold action 0.
    actions: Tensor<2, Int>,
    /// Host copy of `actions`, time-major.
    actions_host: Vec<u32>,
    mask: Tensor<1>,
    mask_host: Vec<f32>,
    count: f32,
}

impl Prepared {
    /// Time-major row r = t·B + b of batch-major index b·T + t.
    fn batch_index(&self, row: usize) -> usize {
        (row % self.b) * self.t + row / self.b
    }
}

/// Reorders per-step values from batch-major (b·T + t) to time-major (t·B + b).
fn time_major<T: Copy>(v: &[T], b: usize, t: usize, width: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    for step in 0..t {
        for seq in 0..b {
            let i = (seq * t + step) * width;
            out.extend_from_slice(&v[i..i + width]);
        }
    }
    out
}

fn tensor1(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

fn tensor2(v: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

/// The network's output for a prepared batch, split into its parts.
struct Output {
    /// `[n, A]`.
    log_probs: Tensor<2>,
    /// `[n]`.
    values: Tensor<1>,
    /// `[n, A + 1]`, logits then value.
    raw: Tensor<2>,
}

fn prepare(net: &Net, c: &PolicyConfig, batch: &SequenceBatch, device: &Device) -> Prepared {
    batch.check(c.demo_len, c.feature_dim, c.hidden, c.n_actions());
    let (b, t, l, f) = (batch.b, batch.t, c.demo_len, c.feature_dim);
    let chunk = l * f;

    // Most steps of a sequence share a chunk, so the demo GRU runs once per distinct chunk.
    let mut unique: HashMap<Vec<u32>, i32> = HashMap::new();
    let mut chunks: Vec<&[f32]> = Vec::new();
    let mut index = Vec::with_capacity(b * t);
    for step in 0..t {
        for seq in 0..b {
            let i = seq * t + step;
            let features = &batch.demo_features[i * chunk..(i + 1) * chunk];
            let key: Vec<u32> = features.iter().map(|x| x.to_bits()).collect();
            let id = *unique.entry(key).or_insert_with(|| {
                chunks.push(features);
                (chunks.len() - 1) as i32
            });
            index.push(id);
        }
    }
    let demo_xs = (0..l)
        .map(|i| {
            let rows: Vec<f32> = chunks
                .iter()
                .flat_map(|c| &c[i * f..(i + 1) * f])
                .copied()
                .collect();
            tensor2(rows, [chunks.len(), f], device)
        })
        .collect();
    let encoded = net.encode_demo(demo_xs);
    let index = Tensor::<1, Int>::from_data(TensorData::new(index, [b * t]), device);
    let demo = encoded.select(index);

    let keep = (0..t)
        .map(|step| {
            let factors: Vec<f32> = (0..b)
                .map(|seq| {
                    if batch.reset[seq * t + step] {
                        0.0
                    } else {
                        1.0
                    }
                })
                .collect();
            factors
                .contains(&0.0)
                .then(|| tensor2(factors, [b, 1], device))
        })
        .collect();

    let mask_host = time_major(&batch.mask, b, t, 1);
    let actions_host: Vec<u32> = time_major(&batch.actions, b, t, 1)
        .into_iter()
        .zip(&mask_host)
        .map(|(a, &m)| if m == 0.0 { 0 } else { a })
        .collect();
    let actions_i: Vec<i32> = actions_host.iter().map(|&a| a as i32).collect();
    let count = mask_host.iter().sum::<f32>().max(1.0);
    Prepared {
        b,
        t,
        xs: time_major(&batch.features, b, t, f)
            .chunks_exact(b * f)
            .map(|rows| tensor2(rows.to_vec(), [b, f], device))
            .collect(),
        h0: tensor2(batch.h0.clone(), [b, c.hidden], device),
        keep,
        demo,
        actions: Tensor::<2, Int>::from_data(TensorData::new(actions_i, [b * t, 1]), device),
        actions_host,
        mask: tensor1(mask_host.clone(), device),
        mask_host,
        count,
    }
}

fn forward(net: &Net, c: &PolicyConfig, p: &Prepared) -> Output {
    let raw = net.sequence(&p.demo, p.h0.clone(), &p.xs, &p.keep);
    let (n, a) = (p.b * p.t, c.n_actions());
    let log_probs = log_softmax(raw.clone().narrow(1, 0, a), 1);
    let values = raw.clone().narrow(1, a, 1).reshape([n]);
    Output {
        log_probs,
        values,
        raw,
    }
}

/// Advantages normalised over the real steps (mean 0, std 1), as ppo2 does per minibatch;
/// padding gets 0.
fn normalise_advantages(adv: &[f32], mask: &[f32]) -> Vec<f32> {
    let count = mask.iter().sum::<f32>().max(1.0);
    let mean = adv.iter().zip(mask).map(|(a, m)| a * m).sum::<f32>() / count;
    let var = adv
        .iter()
        .zip(mask)
        .map(|(a, m)| m * (a - mean) * (a - mean))
        .sum::<f32>()
        / count;
    let std = var.sqrt();
    adv.iter()
        .zip(mask)
        .map(|(a, &m)| {
            if m == 0.0 {
                0.0
            } else {
                (a - mean) / (std + 1e-8)
            }
        })
        .collect()
}

/// A time-major copy of a target with padding zeroed, so garbage there cannot reach the loss.
fn target(v: &[f32], p: &Prepared) -> Vec<f32> {
    time_major(v, p.b, p.t, 1)
        .into_iter()
        .zip(&p.mask_host)
        .map(|(x, &m)| if m == 0.0 { 0.0 } else { x })
        .collect()
}

/// The real-step counts of the whole minibatch: every shard's means divide by these, so the
/// shards' losses and gradients add up to the whole batch's.
#[derive(Clone, Copy)]
struct Counts {
    ppo: f32,
    sl: f32,
}

/// What every shard of a step shares.
#[derive(Clone, Copy)]
struct StepSettings<'a> {
    config: &'a PolicyConfig,
    hyper: &'a PpoHyper,
    sil: &'a SilHyper,
    device: &'a Device,
    counts: Counts,
    beta: f32,
}

/// One shard's sequences: PPO (with advantages already normalised over the whole minibatch),
/// SL and SIL.
struct Shard {
    ppo: Option<(SequenceBatch, PpoTargets)>,
    sl: Option<SequenceBatch>,
    sil: Option<(SequenceBatch, SilTargets)>,
}

/// A shard's gradients and its shares of the step's statistics.
struct ShardOutput {
    grads: Vec<Tensor<2>>,
    policy_loss: f32,
    value_loss: f32,
    entropy: f32,
    sl_loss: f32,
    sl_accuracy: f32,
    sil_policy_loss: f32,
    sil_value_loss: f32,
    /// Σ ½(log π − log π_old)² over the shard's real PPO steps.
    kl_sum: f32,
    /// Real PPO steps whose ratio left [1 − ε, 1 + ε].
    clipped: f32,
}

/// L_PPO (Eq. 2) + β·L_SL (Eq. 3) + L_SIL on one shard, and its gradients with respect to
/// `net`.
fn shard_step(net: &Net, settings: StepSettings, shard: &Shard) -> ShardOutput {
    let StepSettings {
        config: c,
        hyper: h,
        device,
        counts,
        beta,
        ..
    } = settings;
    let leaves = net.to_autodiff_leaves();
    let mut total: Option<Tensor<1>> = None;
    let mut reported: Vec<Tensor<1>> = Vec::new();
    let mut ppo_host = None;
    if let Some((batch, targets)) = &shard.ppo {
        let mut p = prepare(&leaves, c, batch, device);
        p.count = counts.ppo;
        let out = forward(&leaves, c, &p);
        let log_pa = loss::action_log_probs(out.log_probs.clone(), p.actions.clone());
        let old_log_probs = target(&targets.old_log_probs, &p);
        let inputs = PpoInputs {
            old_log_probs: tensor1(old_log_probs.clone(), device),
            advantages: tensor1(target(&targets.advantages, &p), device),
            returns: tensor1(target(&targets.returns, &p), device),
            old_values: tensor1(target(&targets.old_values, &p), device),
            mask: p.mask.clone(),
            count: p.count,
        };
        let terms = loss::ppo_loss(log_pa.clone(), out.log_probs, out.values, &inputs, h.clip);
        let l = terms.policy.clone() + terms.value.clone().mul_scalar(h.value_coef)
            - terms.entropy.clone().mul_scalar(h.entropy_coef);
        total = Some(l);
        reported.extend([terms.policy, terms.value, terms.entropy]);
        ppo_host = Some((log_pa.detach(), old_log_probs, p.mask_host));
    }
    let mut sl_host = None;
    if let Some(batch) = &shard.sl {
        let mut p = prepare(&leaves, c, batch, device);
        p.count = counts.sl;
        let out = forward(&leaves, c, &p);
        let log_pa = loss::action_log_probs(out.log_probs, p.actions.clone());
        let l = loss::sl_loss(log_pa, &p.mask, p.count);
        total = Some(match total {
            Some(t) => t + l.clone().mul_scalar(beta),
            None => l.clone().mul_scalar(beta),
        });
        reported.push(l);
        sl_host = Some((out.raw.detach(), p));
    }
    let with_sil = shard.sil.is_some();
    if let Some((batch, targets)) = &shard.sil {
        let p = prepare(&leaves, c, batch, device);
        let out = forward(&leaves, c, &p);
        let log_pa = loss::action_log_probs(out.log_probs, p.actions.clone());
        let inputs = SilInputs {
            returns: tensor1(target(&targets.returns, &p), device),
            weights: tensor1(target(&targets.weights, &p), device),
            count: targets.count,
        };
        let terms = loss::sil_loss(log_pa, out.values, &inputs, settings.sil.max_advantage);
        let l = terms.policy.clone() + terms.value.clone().mul_scalar(settings.sil.value_coef);
        total = Some(match total {
            Some(t) => t + l,
            None => l,
        });
        reported.extend([terms.policy, terms.value]);
    }
    let total = total.expect("a shard has a batch");

    // Read the reported terms before backward consumes the graph.
    let values = network::to_vec(Tensor::cat(
        reported.into_iter().map(|t| t.detach()).collect(),
        0,
    ));
    let mut values = values.into_iter();
    let mut out = ShardOutput {
        grads: Vec::new(),
        policy_loss: 0.0,
        value_loss: 0.0,
        entropy: 0.0,
        sl_loss: 0.0,
        sl_accuracy: 0.0,
        sil_policy_loss: 0.0,
        sil_value_loss: 0.0,
        kl_sum: 0.0,
        clipped: 0.0,
    };
    if let Some((log_pa, old, mask)) = ppo_host {
        out.policy_loss = values.next().unwrap_or_default();
        out.value_loss = values.next().unwrap_or_default();
        out.entropy = values.next().unwrap_or_default();
        for ((lp, o), m) in network::to_vec(log_pa).iter().zip(&old).zip(&mask) {
            if *m != 0.0 {
                let d = lp - o;
                out.kl_sum += 0.5 * d * d;
                if (d.exp() - 1.0).abs() > h.clip {
                    out.clipped += 1.0;
                }
            }
        }
    }
    if let Some((raw, p)) = sl_host {
        out.sl_loss = values.next().unwrap_or_default();
        out.sl_accuracy = sl_accuracy(&network::to_vec(raw), &p, c.n_actions());
    }
    if with_sil {
        out.sil_policy_loss = values.next().unwrap_or_default();
        out.sil_value_loss = values.next().unwrap_or_default();
    }

    let grads = total.backward();
    out.grads = leaves
        .tensors()
        .iter()
        .map(|p| {
            p.grad(&grads)
                .unwrap_or_else(|| p.clone().inner().zeros_like())
        })
        .collect();
    out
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

    /// The network's configuration.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// The hyper-parameters in use.
    pub fn hyper(&self) -> &PpoHyper {
        &self.hyper
    }

    /// Changes the learning rate (for annealing); the rest of the optimiser state stays.
    pub fn set_learning_rate(&mut self, lr: f64) {
        self.hyper.lr = lr;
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
        let Objectives { ppo, sl, beta, sil } = objectives;
        if ppo.is_none() && sl.is_none() && sil.is_none() {
            return TrainStats::default();
        }
        let c = self.config;
        let count = |b: &SequenceBatch| b.mask.iter().sum::<f32>().max(1.0);
        let ppo = ppo.map(|(batch, targets)| {
            batch.check(c.demo_len, c.feature_dim, c.hidden, c.n_actions());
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
            b.check(c.demo_len, c.feature_dim, c.hidden, c.n_actions());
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
        let grads = grads.expect("at least one shard");
        let norm = Adam::global_norm(&grads);
        stats.grad_norm = norm;
        let scale = if norm.is_finite() && norm > hyper.max_grad_norm {
            hyper.max_grad_norm / norm
        } else {
            1.0
        };
        let params = self.net.tensors();
        self.net = Net::from_tensors(self.adam.step(params, grads, hyper.lr, scale));
        stats
    }

    /// Logits (B × T × A) and values (B × T) for a batch, batch-major, without a gradient
    /// step.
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

/// Fraction of real SL steps whose arg-max action is the demo's action.
fn sl_accuracy(raw: &[f32], p: &Prepared, a: usize) -> f32 {
    let mut hits = 0.0f32;
    for (row, out) in raw.chunks_exact(a + 1).enumerate() {
        if p.mask_host[row] == 0.0 {
            continue;
        }
        let logits = &out[..a];
        let best = (0..a)
            .max_by(|&i, &j| logits[i].total_cmp(&logits[j]).then(j.cmp(&i)))
            .expect("at least one action");
        if best == p.actions_host[row] as usize {
            hits += 1.0;
        }
    }
    hits / p.count
}
