"""The policy side of the env–policy contract on torch tensors: one sampler, the hold, the relative actions.

The constants come from :mod:`envs.contract`, which states the rules; this module applies
them to batched tensors for the rollout, ``predict``, the loss and the exported TorchScript
files (every function here is TorchScript-compatible), so each rule has one torch form.
``tests/test_contract.py`` checks :func:`apply_detection_hold` against the contract's numpy form.
"""

from __future__ import annotations

import math
from typing import Optional

import torch as th

from envs.contract import HOVER, N_HEADINGS, NOT_DETECTING, OBS_DISTANCE, OBS_SCAN, OBS_X, OBS_Y


def normalized_log_probs(logits: th.Tensor) -> th.Tensor:
    """Normalized log-probabilities ``log softmax`` over the last dimension (one fused kernel;
    ``Categorical``'s ``logits - logsumexp`` is the same function in six kernels)."""
    return th.log_softmax(logits, dim=-1)


def categorical_entropy(log_probs: th.Tensor) -> th.Tensor:
    """Entropy ``−Σ_k p_k log p_k`` of each row of normalized log-probabilities (eq. 29's H per branch)."""
    return -(log_probs.exp() * log_probs).sum(dim=-1)


def sample_categorical(log_probs: th.Tensor, uniform: Optional[th.Tensor] = None) -> th.Tensor:  # noqa: UP045
    """One draw per row from normalized log-probabilities (..., K) by inverse-CDF sampling, int64 (...,).

    ``index = #{k : CDF_k < u}`` with ``u ~ U[0, 1)`` from torch's generator, or the caller's ``uniform``
    (..., 1) (the evaluation's per-episode streams, :mod:`sb3_murppo.evaluation.episodes`); a zero-probability
    category is never drawn, and the clamp guards a last CDF entry that rounds below u.
    """
    cdf = log_probs.exp().cumsum(dim=-1)
    if uniform is None:
        uniform = th.rand(log_probs.shape[:-1] + (1,), device=log_probs.device, dtype=cdf.dtype)
    return (cdf < uniform).sum(dim=-1).clamp_(max=log_probs.shape[-1] - 1)


def stack_branches(move: th.Tensor, scan: th.Tensor) -> th.Tensor:
    """The two branches' rows (logits or log-probabilities) in one (..., 2, K) tensor, K the wider branch's
    actions. With the paper's 8 sectors both have 9; with another ``n_sectors`` the narrower one is padded
    with −inf: probability 0, never drawn (see :func:`sample_branches`) and never the argmax."""
    width = max(move.shape[-1], scan.shape[-1])
    if move.shape[-1] != width:
        move = th.nn.functional.pad(move, (0, width - move.shape[-1]), value=-math.inf)
    if scan.shape[-1] != width:
        scan = th.nn.functional.pad(scan, (0, width - scan.shape[-1]), value=-math.inf)
    return th.stack([move, scan], dim=-2)


def branch_log_probs(move_logits: th.Tensor, scan_logits: th.Tensor) -> th.Tensor:
    """Both branches' normalized log-probabilities in one (..., 2, K) tensor (:func:`stack_branches`),
    normalized together in one kernel."""
    return normalized_log_probs(stack_branches(move_logits, scan_logits))


def sample_branches(log_probs: th.Tensor, n_actions: tuple[int, int], uniform: Optional[th.Tensor] = None  # noqa: UP045
                    ) -> th.Tensor:
    """One (move, scan) draw per row of :func:`branch_log_probs`'s (..., 2, K), int64 (..., 2).

    ``n_actions`` (move, scan) are the branches' own sizes: a draw that rounding pushes past a branch's last
    real category (into the padding) is clamped back to it, as :func:`sample_categorical` does for K."""
    actions = sample_categorical(log_probs, uniform)
    if min(n_actions) < log_probs.shape[-1]:
        highs = th.tensor([n_actions[0] - 1, n_actions[1] - 1], device=actions.device)
        actions = th.minimum(actions, highs)
    return actions


# TorchScript reads no module globals, so the contract's constants enter as default arguments
# (evaluated once, when the functions are defined).


def scan_heading(observations: th.Tensor, obs_scan: int = OBS_SCAN, n_headings: int = N_HEADINGS) -> th.Tensor:
    """The scan action 0..N_HEADINGS that produced each observation's scan field (``envs.contract``)."""
    return th.round(observations[..., obs_scan] * float(n_headings)).long()


def detection_held(observations: th.Tensor, distance_fields: Optional[th.Tensor] = None,  # noqa: UP045
                   team_fields: Optional[th.Tensor] = None, team_at_most: float = 1.0,  # noqa: UP045
                   obs_distance: int = OBS_DISTANCE, not_detecting: float = NOT_DETECTING) -> th.Tensor:
    """Where the detection hold decides the action (``envs.contract.holds``): the observation shows a detection
    (d̂/d_max < 1). With several emitters (``distance_fields`` and ``team_fields``, the bands' d and n
    indices, ``envs.contract.band_hold_fields``; docs/model.md §11), only while a band it detects has
    n <= ``team_at_most``."""
    if distance_fields is None or team_fields is None or distance_fields.numel() == 0:
        return observations[..., obs_distance] < not_detecting
    distances = observations.index_select(-1, distance_fields)
    teams = observations.index_select(-1, team_fields)
    return ((distances < not_detecting) & (teams <= team_at_most)).any(dim=-1)


def apply_detection_hold(observations: th.Tensor, actions: th.Tensor, hover: int = HOVER,
                         n_sectors: int = N_HEADINGS, obs_scan: int = OBS_SCAN,
                         distance_fields: Optional[th.Tensor] = None,  # noqa: UP045
                         team_fields: Optional[th.Tensor] = None, team_at_most: float = 1.0,  # noqa: UP045
                         holding: Optional[th.Tensor] = None  # noqa: UP045
                         ) -> th.Tensor:
    """Hover and keep the scan heading where :func:`detection_held` (``docs/model.md`` §9.3, §11); ``holding``:
    that mask, where the caller has it already.

    ``observations`` (..., n), ``actions`` (..., 2) int64; returns a new action tensor.
    """
    held_scan = scan_heading(observations, obs_scan, n_sectors)
    held = th.stack([th.full_like(held_scan, hover), held_scan], dim=-1)
    if holding is None:
        holding = detection_held(observations, distance_fields, team_fields, team_at_most)
    return th.where(holding.unsqueeze(-1), held, actions)


def relative_scan_index(observations: th.Tensor, n_headings: int = N_HEADINGS, obs_scan: int = OBS_SCAN) -> th.Tensor:
    """For each absolute scan action a (0 off, 1..n_headings sectors), the index of the relative-scan logit
    that scores it (``docs/model.md`` §9.5), shape (..., 1 + N_HEADINGS), int64.

    Relative logit 0 is "off"; relative logit 1 + o turns the beam o sectors counter-clockwise from
    the current heading s (read from the observation; an idle sensor counts as heading 1). So
    absolute action a >= 1 is scored by relative logit ``1 + (a − s) mod N_HEADINGS``. A permutation
    per row: the absolute distribution is the relative one relabelled, so log-probabilities and
    entropies agree.
    """
    current = scan_heading(observations, obs_scan, n_headings).clamp(min=1)
    headings = th.arange(1, n_headings + 1, device=observations.device)
    turn = 1 + (headings - current.unsqueeze(-1)) % n_headings
    return th.cat([th.zeros_like(turn[..., :1]), turn], dim=-1)


def approach_heading(observations: th.Tensor, key_area_centres: th.Tensor, map_size: th.Tensor,
                     n_headings: int = N_HEADINGS, obs_x: int = OBS_X, obs_y: int = OBS_Y) -> th.Tensor:
    """The move heading 1..N_HEADINGS nearest to the bearing from each UAV to its nearest key-area centre
    (``docs/model.md`` §9.5), int64 (...,); 1 for a UAV within half a metre of the centre.

    ``key_area_centres`` (K, 2) and ``map_size`` (2,) in metres: the position is the observation's
    (x, y) times the map size. The same rounding as ``envs.contract.heading_towards``.
    """
    position = th.stack([observations[..., obs_x], observations[..., obs_y]], dim=-1) * map_size
    offsets = key_area_centres - position.unsqueeze(-2)  # (..., K, 2)
    distances = th.linalg.vector_norm(offsets, dim=-1)
    closest = th.nn.functional.one_hot(distances.argmin(dim=-1), distances.shape[-1]).to(offsets.dtype)
    nearest = (offsets * closest.unsqueeze(-1)).sum(dim=-2)
    sector = 2.0 * math.pi / n_headings
    heading = th.remainder(th.round(th.atan2(nearest[..., 1], nearest[..., 0]) / sector).long(), n_headings) + 1
    arrived = distances.min(dim=-1).values < 0.5
    return th.where(arrived, th.ones_like(heading), heading)


def relative_move_index(observations: th.Tensor, key_area_centres: th.Tensor, map_size: th.Tensor,
                        n_headings: int = N_HEADINGS) -> th.Tensor:
    """For each absolute move action a (0 hover, 1..8 headings), the index of the relative-move logit
    that scores it (``docs/model.md`` §9.5), shape (..., 1 + N_HEADINGS), int64.

    Relative logit 0 is "hover"; relative logit 1 + o flies o sectors counter-clockwise of the heading
    towards the nearest key-area centre (:func:`approach_heading`). A permutation per row, like
    :func:`relative_scan_index`: the absolute distribution is the relative one relabelled.
    """
    reference = approach_heading(observations, key_area_centres, map_size, n_headings)
    headings = th.arange(1, n_headings + 1, device=observations.device)
    turn = 1 + (headings - reference.unsqueeze(-1)) % n_headings
    return th.cat([th.zeros_like(turn[..., :1]), turn], dim=-1)


def absolute_frame_logits(observations: th.Tensor, move_logits: th.Tensor, scan_logits: th.Tensor,
                          relative_scan: bool, relative_move: bool,
                          key_area_centres: Optional[th.Tensor],  # noqa: UP045 (TorchScript reads Optional)
                          map_size: Optional[th.Tensor],  # noqa: UP045
                          n_sectors: int = N_HEADINGS) -> tuple[th.Tensor, th.Tensor]:
    """The branches' (move, scan) logits in the absolute action frame (``docs/model.md`` §9.5), for every
    policy and the exported files: where the scan or move is relative, each row's logits are gathered
    by :func:`relative_scan_index` / :func:`relative_move_index` (a permutation, the same law relabelled).
    ``key_area_centres`` (K, 2) and ``map_size`` (2,) are the move frame, needed with ``relative_move``."""
    if relative_scan:
        scan_logits = scan_logits.gather(-1, relative_scan_index(observations, n_sectors))
    if relative_move:
        assert key_area_centres is not None and map_size is not None, "relative_move needs its move frame"
        move_logits = move_logits.gather(-1, relative_move_index(observations, key_area_centres, map_size))
    return move_logits, scan_logits
