"""Loss pieces shared by the PPO-family algorithms of the plugin (``docs/model.md`` §9).

One clipped surrogate for every algorithm and branch, and the per-UAV mean that the
MURPPO loss takes over a sample mask.
"""

from __future__ import annotations

import torch as th


def clipped_surrogate(ratio: th.Tensor, advantages: th.Tensor, clip_range: float) -> th.Tensor:
    """PPO's clipped objective per sample, ``min(ρ A, clip(ρ, 1 − ε, 1 + ε) A)`` (eqs. 19, 23-24)."""
    return th.min(ratio * advantages, th.clamp(ratio, 1 - clip_range, 1 + clip_range) * advantages)


def masked_agent_mean(values: th.Tensor, mask: th.Tensor | None = None) -> th.Tensor:
    """Mean over the sample dimension of agent-major ``(m, B)`` values: all samples, or where ``mask``.

    A UAV with no masked sample gets 0 (its term then gives no gradient).
    """
    if mask is None:
        return values.mean(dim=1)
    weights = mask.to(values.dtype)
    return (values * weights).sum(dim=1) / weights.sum(dim=1).clamp(min=1.0)
