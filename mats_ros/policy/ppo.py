"""PPO pieces: generalised advantage estimation and the clipped-surrogate / imitation losses.

All tensors are flat over (time x robots) unless stated. Shapes:
``rewards, values, dones: [T, B]``, ``last_value: [B]`` -> ``advantages, returns: [T, B]``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def gae(rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, last_value: np.ndarray,
        gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation.

    ``dones[t, b]`` is True when step ``t`` ended robot ``b``'s episode (no bootstrap across it).
    Returns ``(advantages float32 [T, B], returns float32 [T, B])``.
    """
    t_len = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float32)
    last = np.zeros(rewards.shape[1], dtype=np.float32)
    next_value = last_value.astype(np.float32)
    for t in range(t_len - 1, -1, -1):
        nonterminal = 1.0 - dones[t].astype(np.float32)
        delta = rewards[t] + gamma * next_value * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
        next_value = values[t]
    return adv, adv + values


def ppo_loss(logits: torch.Tensor, values: torch.Tensor, actions: torch.Tensor, old_logp: torch.Tensor,
             advantages: torch.Tensor, returns: torch.Tensor, clip: float, value_coef: float,
             entropy_coef: float) -> tuple[torch.Tensor, dict[str, float]]:
    """Clipped PPO objective on one minibatch (``logits [n, 5]``, the rest ``[n]``).

    Advantages are normalised within the minibatch. Returns ``(loss, stats)``.
    """
    logp_all = F.log_softmax(logits, dim=-1)
    logp = logp_all.gather(1, actions[:, None]).squeeze(1)
    ratio = torch.exp(logp - old_logp)
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    pg = -torch.min(ratio * adv, torch.clamp(ratio, 1 - clip, 1 + clip) * adv).mean()
    v_loss = 0.5 * (values - returns).pow(2).mean()
    entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
    loss = pg + value_coef * v_loss - entropy_coef * entropy
    with torch.no_grad():
        clipfrac = ((ratio - 1).abs() > clip).float().mean()
        approx_kl = (old_logp - logp).mean()
    return loss, {"losses/policy": pg.item(), "losses/value": v_loss.item(), "entropy": entropy.item(),
                  "losses/clipfrac": float(clipfrac), "losses/approx_kl": float(approx_kl)}


def imitation_loss(logits: torch.Tensor, values: torch.Tensor, target_probs: torch.Tensor,
                   returns: torch.Tensor, value_coef: float) -> tuple[torch.Tensor, dict[str, float]]:
    """Behaviour cloning: cross-entropy to the expert's action distribution ``target_probs [n, 5]``
    plus the value regression (so PPO starts with a fitted critic)."""
    logp_all = F.log_softmax(logits, dim=-1)
    ce = -(target_probs * logp_all).sum(-1).mean()
    v_loss = 0.5 * (values - returns).pow(2).mean()
    loss = ce + value_coef * v_loss
    with torch.no_grad():
        entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
        agree = (logits.argmax(-1) == target_probs.argmax(-1)).float().mean()
    return loss, {"losses/bc": ce.item(), "losses/value": v_loss.item(), "entropy": float(entropy),
                  "losses/bc_argmax_agree": float(agree)}
