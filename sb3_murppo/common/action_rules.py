"""The policy side of the env–policy contract on torch tensors: one sampler, the hold, the relative scan.

The constants come from :mod:`envs.contract`, which states the rules; this module applies
them to batched tensors for the rollout, ``predict``, the loss and the exported TorchScript
files (every function here is TorchScript-compatible), so each rule has one torch form.
``tests/test_contract.py`` checks :func:`apply_detection_hold` against the contract's numpy form.
"""

from __future__ import annotations

import torch as th

from envs.contract import HOVER, N_HEADINGS, NOT_DETECTING, OBS_DISTANCE, OBS_SCAN


def normalized_log_probs(logits: th.Tensor) -> th.Tensor:
    """Normalized log-probabilities ``log softmax`` over the last dimension (one fused kernel;
    ``Categorical``'s ``logits - logsumexp`` is the same function in six kernels)."""
    return th.log_softmax(logits, dim=-1)


def categorical_entropy(log_probs: th.Tensor) -> th.Tensor:
    """Entropy ``−Σ_k p_k log p_k`` of each row of normalized log-probabilities (eq. 29's H per branch)."""
    return -(log_probs.exp() * log_probs).sum(dim=-1)


def sample_categorical(log_probs: th.Tensor) -> th.Tensor:
    """One draw per row from normalized log-probabilities (..., K) by inverse-CDF sampling, int64 (...,).

    ``index = #{k : CDF_k < u}`` with ``u ~ U[0, 1)`` from torch's generator; a zero-probability
    category is never drawn, and the clamp guards a last CDF entry that rounds below u.
    """
    cdf = log_probs.exp().cumsum(dim=-1)
    uniform = th.rand(log_probs.shape[:-1] + (1,), device=log_probs.device, dtype=cdf.dtype)
    return (cdf < uniform).sum(dim=-1).clamp_(max=log_probs.shape[-1] - 1)


# TorchScript reads no module globals, so the contract's constants enter as default arguments
# (evaluated once, when the functions are defined).


def scan_heading(observations: th.Tensor, obs_scan: int = OBS_SCAN, n_headings: int = N_HEADINGS) -> th.Tensor:
    """The scan action 0..N_HEADINGS that produced each observation's scan field (``envs.contract``)."""
    return th.round(observations[..., obs_scan] * float(n_headings)).long()


def detection_held(observations: th.Tensor, obs_distance: int = OBS_DISTANCE,
                   not_detecting: float = NOT_DETECTING) -> th.Tensor:
    """Where the detection hold decides the action: the observation shows a detection (d̂/d_max < 1)."""
    return observations[..., obs_distance] < not_detecting


def apply_detection_hold(observations: th.Tensor, actions: th.Tensor, hover: int = HOVER) -> th.Tensor:
    """Hover and keep the scan heading where the observation shows a detection (``docs/model.md`` §9.3).

    ``observations`` (..., 9), ``actions`` (..., 2) int64; returns a new action tensor.
    """
    held_scan = scan_heading(observations)
    held = th.stack([th.full_like(held_scan, hover), held_scan], dim=-1)
    return th.where(detection_held(observations).unsqueeze(-1), held, actions)


def relative_scan_index(observations: th.Tensor, n_headings: int = N_HEADINGS) -> th.Tensor:
    """For each absolute scan action a (0 off, 1..8 headings), the index of the relative-scan logit
    that scores it (``docs/model.md`` §9.5), shape (..., 1 + N_HEADINGS), int64.

    Relative logit 0 is "off"; relative logit 1 + o turns the beam o sectors counter-clockwise from
    the current heading s (read from the observation; an idle sensor counts as heading 1). So
    absolute action a >= 1 is scored by relative logit ``1 + (a − s) mod N_HEADINGS``. A permutation
    per row: the absolute distribution is the relative one relabelled, so log-probabilities and
    entropies agree.
    """
    current = scan_heading(observations).clamp(min=1)
    headings = th.arange(1, n_headings + 1, device=observations.device)
    turn = 1 + (headings - current.unsqueeze(-1)) % n_headings
    return th.cat([th.zeros_like(turn[..., :1]), turn], dim=-1)
