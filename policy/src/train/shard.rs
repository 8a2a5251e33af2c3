//! One gradient shard of a training step: L_PPO + β·L_SL + L_SIL over its share of the
//! minibatch, and its gradients. Shards run on threads of their own and are summed in shard
//! order, so a step's result does not depend on which finishes first.

use super::prepared::*;
use super::*;

/// The real-step counts of the whole minibatch: every shard's means divide by these, so the
/// shards' losses and gradients add up to the whole batch's.
#[derive(Clone, Copy)]
pub(super) struct Counts {
    pub(super) ppo: f32,
    pub(super) sl: f32,
}

/// What every shard of a step shares.
#[derive(Clone, Copy)]
pub(super) struct StepSettings<'a> {
    pub(super) config: &'a PolicyConfig,
    pub(super) hyper: &'a PpoHyper,
    pub(super) sil: &'a SilHyper,
    pub(super) device: &'a Device,
    pub(super) counts: Counts,
    pub(super) beta: f32,
}

/// One shard's sequences: PPO (with advantages already normalised over the whole minibatch),
/// SL and SIL.
pub(super) struct Shard {
    pub(super) ppo: Option<(SequenceBatch, PpoTargets)>,
    pub(super) sl: Option<SequenceBatch>,
    pub(super) sil: Option<(SequenceBatch, SilTargets)>,
}

/// A shard's gradients and its shares of the step's statistics.
pub(super) struct ShardOutput {
    pub(super) grads: Vec<Tensor<2>>,
    pub(super) policy_loss: f32,
    pub(super) value_loss: f32,
    pub(super) entropy: f32,
    pub(super) sl_loss: f32,
    pub(super) sl_accuracy: f32,
    pub(super) sil_policy_loss: f32,
    pub(super) sil_value_loss: f32,
    /// Σ ½(log π − log π_old)² over the shard's real PPO steps.
    pub(super) kl_sum: f32,
    /// Real PPO steps whose ratio left [1 − ε, 1 + ε].
    pub(super) clipped: f32,
}

/// L_PPO (Eq. 2) + β·L_SL (Eq. 3) + L_SIL on one shard, and its gradients with respect to
/// `net`.
pub(super) fn shard_step(net: &Net, settings: StepSettings, shard: &Shard) -> ShardOutput {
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
        let log_pa = out.policy.log_prob(&p.actions);
        let old_log_probs = target(&targets.old_log_probs, &p);
        let inputs = PpoInputs {
            old_log_probs: tensor1(old_log_probs.clone(), device),
            advantages: tensor1(target(&targets.advantages, &p), device),
            returns: tensor1(target(&targets.returns, &p), device),
            old_values: tensor1(target(&targets.old_values, &p), device),
            mask: p.mask.clone(),
            count: p.count,
        };
        let entropy = out.policy.entropy();
        let terms = loss::ppo_loss(log_pa.clone(), entropy, out.values, &inputs, h.clip);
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
        let log_pa = out.policy.log_prob(&p.actions);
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
        let log_pa = out.policy.log_prob(&p.actions);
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
        out.sl_accuracy = sl_accuracy(&network::to_vec(raw), &p, c);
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
