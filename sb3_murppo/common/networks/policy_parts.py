"""Pieces both policy families share: net_arch parsing, init, the two-group optimizer."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from envs.contract import N_MOVES, SECTOR_COUNTS, band_hold_fields, band_team_at_most, n_sectors_of, observation_names
from sb3_murppo.common.networks.action_rules import absolute_frame_logits
from sb3_murppo.common.networks.per_uav import BatchedLinear

# ActorCriticPolicy constructor arguments that mean nothing for these discrete, batched policies.
UNUSED_SB3_PARAMETERS = ("use_sde", "log_std_init", "squash_output", "full_std", "sde_net_arch", "use_expln",
                         "share_features_extractor")


def refuse_misplaced_arguments(policy_class: type, arguments: dict[str, Any]) -> None:
    """A one-line ``ValueError`` for a keyword that ``policy_class`` names in its ``misplaced_arguments`` (an
    argument that belongs elsewhere, with where), as the policy's constructor and the algorithm's check of
    ``policy_kwargs`` (``validation.check_policy_arguments``) both refuse it."""
    misplaced = getattr(policy_class, "misplaced_arguments", {})
    for key in arguments:
        if key in misplaced:
            raise ValueError(f"policy_kwargs {key}={arguments[key]!r} is invalid: {misplaced[key]}")


def normalize_net_arch(net_arch: list[int] | dict[str, list[int]] | None) -> dict[str, list[int]]:
    """``None`` → 64-64 for both; a list → the same sizes for actor and critic; a dict is checked."""
    if net_arch is None:
        net_arch = dict(pi=[64, 64], vf=[64, 64])
    elif isinstance(net_arch, list):
        net_arch = dict(pi=list(net_arch), vf=list(net_arch))
    if (not isinstance(net_arch, dict) or set(net_arch) != {"pi", "vf"}
            or not all(isinstance(v, list) and v for v in net_arch.values())
            or not all(isinstance(size, int) and not isinstance(size, bool) and size >= 1
                       for v in net_arch.values() for size in v)):
        raise ValueError(f"net_arch={net_arch!r} is invalid: a non-empty list of layer sizes (integers >= 1) or "
                         "dict(pi=[...], vf=[...])")
    return net_arch


def check_action_space(action_space: Any, who: str) -> int:
    """The scanner's ``n_sectors`` of a (move, scan) ``MultiDiscrete`` action space, or a ``ValueError``."""
    nvec = tuple(int(v) for v in action_space.nvec) if isinstance(action_space, spaces.MultiDiscrete) else ()
    if len(nvec) != 2 or nvec[0] != N_MOVES or n_sectors_of(nvec) not in SECTOR_COUNTS:
        raise ValueError(f"{who} needs action_space MultiDiscrete([9, n_sectors + 1]) (move, scan) with n_sectors "
                         f"in {SECTOR_COUNTS}, got {action_space}")
    return n_sectors_of(nvec)


def check_move_frame(relative_move: bool, key_area_centres, map_size
                     ) -> tuple[list[tuple[float, float]] | None, tuple[float, float] | None]:
    """The relative-move frame as plain floats, or a ``ValueError`` naming the missing or bad field."""
    if not relative_move:
        return None, None
    try:
        centres = [(float(x), float(y)) for x, y in key_area_centres]
        size = (float(map_size[0]), float(map_size[1]))
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"relative_move=True needs key_area_centres=[(x, y), ...] and map_size=(width, height) in "
                         f"metres, got key_area_centres={key_area_centres!r}, map_size={map_size!r} (the algorithms "
                         "fill both from an env made by envs.make_vec_env)") from None
    if not centres or min(size) <= 0:
        raise ValueError(f"relative_move=True needs at least one key-area centre and a positive map size, got "
                         f"key_area_centres={key_area_centres!r}, map_size={map_size!r}")
    return centres, size


def check_band_hold(band_hold, observation_space: spaces.Space) -> tuple[int, int, int] | None:
    """The detection hold's band rule ``(n_sources, n_uavs, min_detecting)`` as ints (docs/model.md §11), None
    for one emitter, or a ``ValueError`` naming ``band_hold``."""
    if band_hold is None:
        return None
    try:
        n_sources, n_uavs, min_detecting = (int(v) for v in band_hold)
        whole = all(float(v) == int(v) for v in band_hold)
    except (TypeError, ValueError):
        n_sources = n_uavs = min_detecting = whole = 0
    size = int(np.prod(observation_space.shape))
    if not whole or n_sources < 1 or n_uavs < 1 or min_detecting < 3 or size < len(observation_names(0, 8, n_sources)):
        raise ValueError(f"band_hold={band_hold!r} is invalid: None, or (n_sources, n_uavs, min_detecting) integers "
                         f"with n_sources >= 1, n_uavs >= 1, min_detecting >= 3 and an observation of at least "
                         "9 + 5 n_sources floats (the algorithms fill it from their env's config)")
    return None if n_sources == 1 else (n_sources, n_uavs, min_detecting)


class BandHoldMixin:
    """The detection hold with several emitters (docs/model.md §11) for a policy with ``band_hold``: the bands'
    d and n indices as tensors that move with the module, not in the state dict (a constructor parameter)."""

    band_hold: tuple[int, int, int] | None = None
    hold_team_at_most: float = 1.0

    def _register_band_hold(self) -> None:
        if self.band_hold is None:  # one emitter: the paper's hold reads d alone
            self.hold_distance_fields = self.hold_team_fields = None
            return
        n_sources, n_uavs, min_detecting = self.band_hold
        distances, teams = band_hold_fields(n_sources)
        self.register_buffer("hold_distance_fields", th.tensor(distances, dtype=th.long), persistent=False)
        self.register_buffer("hold_team_fields", th.tensor(teams, dtype=th.long), persistent=False)
        self.hold_team_at_most = band_team_at_most(n_uavs, min_detecting)


class RelativeFramesMixin:
    """The relative scan and move frames (docs/model.md §9.5), for both policy families.

    The branches score turns relative to the current scan heading and headings relative to the bearing
    towards the nearest key-area centre; the actions stay absolute (a permutation of the logits per row).
    """

    relative_scan: bool = False
    relative_move: bool = False

    def _init_frames(self, relative_scan: bool, relative_move: bool, key_area_centres, map_size) -> None:
        """Before ``ActorCriticPolicy.__init__``: the options, the move frame checked."""
        self.relative_scan = relative_scan
        self.relative_move = relative_move
        self.key_area_centres, self.map_size = check_move_frame(relative_move, key_area_centres, map_size)

    def _register_move_frame(self) -> None:
        """In ``_build``: the frame as tensors, not in the state dict (it is a constructor parameter)."""
        if self.relative_move:
            self.register_buffer("move_frame_centres", th.tensor(self.key_area_centres, dtype=th.float32),
                                 persistent=False)
            self.register_buffer("move_frame_size", th.tensor(self.map_size, dtype=th.float32), persistent=False)

    def _frame_parameters(self) -> dict[str, Any]:
        return dict(relative_scan=self.relative_scan, relative_move=self.relative_move,
                    key_area_centres=self.key_area_centres, map_size=self.map_size)

    def absolute_logits(self, observations: th.Tensor, move_logits: th.Tensor, scan_logits: th.Tensor
                        ) -> tuple[th.Tensor, th.Tensor]:
        """The branches' logits in the absolute action frame, from the observations (..., n) they read."""
        return absolute_frame_logits(observations, move_logits, scan_logits, self.relative_scan, self.relative_move,
                                     getattr(self, "move_frame_centres", None), getattr(self, "move_frame_size", None),
                                     scan_logits.shape[-1] - 1)


def check_observation_values(observation: Any, space: spaces.Space) -> None:
    """A ``ValueError`` where an observation to act on holds NaN, an infinity or a value outside the observation
    space's bounds (every field is scaled to [0, 1], docs/model.md §6): the networks would turn it into an
    arbitrary action without any sign of it (a broken sensor feed, a field left in metres). A batch whose shape
    is not the space's is left to SB3's shape check."""
    values = np.asarray(observation.cpu() if isinstance(observation, th.Tensor) else observation, dtype=np.float64)
    if not np.isfinite(values).all():
        bad = np.argwhere(~np.isfinite(values))[0].tolist()
        raise ValueError(f"the observation holds a non-finite value at index {bad}: every observation field is a "
                         "finite number in [0, 1] (docs/model.md §6)")
    if not isinstance(space, spaces.Box) or values.shape[values.ndim - len(space.shape):] != space.shape:
        return
    outside = (values < space.low) | (values > space.high)
    if outside.any():
        bad = np.argwhere(outside)[0].tolist()
        field = bad[values.ndim - len(space.shape):]
        raise ValueError(f"the observation holds {values[tuple(bad)]:g} at index {bad}, outside the observation "
                         f"space's [{space.low[tuple(field)]:g}, {space.high[tuple(field)]:g}]: every observation "
                         "field is scaled to [0, 1] as the env does (docs/model.md §6)")


class TwoGroupPolicyMixin:
    """Actor and critic parameter groups in one optimizer; used by both policy families.

    The policy defines ``actor_trunk``, ``move_branch``, ``scan_branch``, ``critic_trunk``
    and ``value_head``; the algorithm sets each group's rate from its own schedule
    (actor α and critic β, Table 3) before every update. ``predict`` refuses observations that are not finite or
    lie outside the observation space.
    """

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        check_observation_values(observation, self.observation_space)
        return super().predict(observation, state, episode_start, deterministic)

    def actor_parameters(self) -> list[nn.Parameter]:
        memory = getattr(self, "actor_memory", None)  # a recurrent actor's GRU cell (docs/model.md §9.7)
        return [*self.actor_trunk.parameters(), *([] if memory is None else memory.parameters()),
                *self.move_branch.parameters(), *self.scan_branch.parameters()]

    def critic_parameters(self) -> list[nn.Parameter]:
        return [*self.critic_trunk.parameters(), *self.value_head.parameters()]

    def _finish_build(self, lr_schedule: Schedule) -> None:
        """PyTorch's default init instead of SB3's orthogonal one if ``ortho_init=False``; the optimizer."""
        if not self.ortho_init:
            for module in self.modules():
                if isinstance(module, BatchedLinear):
                    with th.no_grad():
                        bound = 1.0 / np.sqrt(module.in_features)
                        module.weight.uniform_(-bound, bound)
                        module.bias.uniform_(-bound, bound)
        self.optimizer = self.optimizer_class(
            [{"params": self.actor_parameters(), "name": "actor"},
             {"params": self.critic_parameters(), "name": "critic"}],
            lr=lr_schedule(1), **self.optimizer_kwargs)

    def _constructor_parameters_with(self, **ours: Any) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(ours)
        for key in UNUSED_SB3_PARAMETERS:
            data.pop(key, None)
        return data


def default_optimizer_kwargs(optimizer_class: type[th.optim.Optimizer],
                             optimizer_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """Unless given: for Adam, SB3's ``eps=1e-5`` and torch's fused (one-kernel) implementation.

    ``fused=True`` is the same Adam update rule as SB3's default for-loop implementation in
    a single kernel per parameter; it roughly halves the optimizer step of these many-small-
    tensor policies on CPU (``benchmarks/bench_train.py``). Pass ``optimizer_kwargs`` to
    choose otherwise (for example ``dict(eps=1e-5)`` for torch's default implementation).
    """
    if optimizer_kwargs is not None:
        return optimizer_kwargs
    return {"eps": 1e-5, "fused": True} if optimizer_class == th.optim.Adam else {}
