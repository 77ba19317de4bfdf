"""Per-UAV deployment: one self-contained TorchScript file per UAV (docs/model.md §9).

Each file maps a local observation (9 floats, 17 with the scan memory, docs/model.md §6) to ``(move, scan)`` with plain
PyTorch (no SB3, no gymnasium): ``torch.jit.load(path)(obs)``. The greedy action of each
branch is taken, then the detection hold rule if the model uses it (docs/model.md §9). A recurrent
actor's file (docs/model.md §9.7) carries its GRU state in and out: ``actions, memory = module(obs, memory)``,
from ``memory = module.initial_memory()`` at each episode's start. A file refuses what the policy's ``predict``
refuses: an observation of another width, or a value that is not finite or lies outside [0, 1].
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from torch import nn

from envs.config import complete_observation_kwargs, message_line
from envs.contract import n_sectors_of, observation_names
from sb3_murppo.common.files import atomic_write
from sb3_murppo.common.networks.action_rules import absolute_frame_logits, apply_detection_hold
from sb3_murppo.common.networks.per_uav import BatchedLayerNorm, BatchedLinear

MANIFEST = "manifest.json"
"""The file of an export folder that describes its ``uav_<i>.pt`` files (:func:`export_uav_policies`)."""
MANIFEST_KEYS = ("n_uavs", "action_nvec", "files")
"""The manifest's keys that a reader of an export folder needs (every export writes them)."""


class UAVActor(nn.Module):
    """One UAV's actor as ordinary layers: obs (n,) or (B, n) → int64 actions (2,) or (B, 2), n = 9 or 17.

    It refuses what the policy's ``predict`` refuses: an observation of another width, or a value that is not
    finite or lies outside the observation space's bounds (every field is scaled to [0, 1], docs/model.md §6),
    which the networks would turn into an arbitrary action."""

    def __init__(self, trunk: nn.Sequential, move: nn.Linear, scan: nn.Linear, detection_hold: bool,
                 id_features: th.Tensor | None = None, relative_scan: bool = False,
                 move_frame: tuple[th.Tensor, th.Tensor] | None = None,
                 band_hold: tuple[th.Tensor, th.Tensor, float] | None = None, *,
                 observation_bounds: tuple[th.Tensor, th.Tensor]):
        super().__init__()
        # the observation space's bounds, per float (the policy's Box): what check_observation reads
        self.register_buffer("observation_low", observation_bounds[0].float().clone())
        self.register_buffer("observation_high", observation_bounds[1].float().clone())
        self.observation_size = int(observation_bounds[0].numel())
        # A shared actor with agent-id input reads [obs, one-hot id]: the id is fixed per file.
        self.register_buffer("id_features", th.zeros(0) if id_features is None else id_features.float().clone())
        self.trunk = trunk
        self.move = move
        self.scan = scan
        self.detection_hold = detection_hold
        self.n_sectors = int(scan.out_features) - 1  # the scanner's sectors: the scan branch's actions but "off"
        self.relative_scan = relative_scan
        # relative_move (docs/model.md §9.5): the key-area centres and map size travel inside the file.
        self.relative_move = move_frame is not None
        self.register_buffer("move_frame_centres", th.zeros(1, 2) if move_frame is None else move_frame[0].clone())
        self.register_buffer("move_frame_size", th.ones(2) if move_frame is None else move_frame[1].clone())
        # the detection hold with several emitters (docs/model.md §11): the bands' d and n indices; empty = one
        empty = th.zeros(0, dtype=th.long)
        self.register_buffer("hold_distance_fields", empty if band_hold is None else band_hold[0].clone())
        self.register_buffer("hold_team_fields", empty.clone() if band_hold is None else band_hold[1].clone())
        self.hold_team_at_most = 1.0 if band_hold is None else float(band_hold[2])

    def check_observation(self, x: th.Tensor) -> None:
        """An error naming the expected width, or the bounds, where ``x`` ((n,) or (B, n)) does not fit the model."""
        if x.dim() not in (1, 2) or x.shape[-1] != self.observation_size:
            raise ValueError("an observation of " + str(self.observation_size) + " floats, or a batch (B, "
                             + str(self.observation_size) + ") of them (manifest.json names them), got shape "
                             + str(x.shape))
        if not bool(th.isfinite(x).all()) or bool((x < self.observation_low).any()) or bool(
                (x > self.observation_high).any()):
            raise ValueError("every observation float must be a finite number in the observation space's bounds, "
                             "[0, 1]: each field is scaled as the env does (docs/model.md §6)")

    def forward(self, obs: th.Tensor) -> th.Tensor:
        self.check_observation(obs)
        single = obs.dim() == 1
        x = obs.float().unsqueeze(0) if single else obs.float()
        actions = self.act(x, self.trunk(self.inputs(x)))
        return actions.squeeze(0) if single else actions

    def inputs(self, x: th.Tensor) -> th.Tensor:
        if self.id_features.numel() > 0:
            return th.cat([x, self.id_features.unsqueeze(0).expand(x.shape[0], -1)], dim=-1)
        return x

    def act(self, x: th.Tensor, latent: th.Tensor) -> th.Tensor:
        """Greedy (move, scan) from the branches' features, then the detection hold."""
        move_logits, scan_logits = absolute_frame_logits(x, self.move(latent), self.scan(latent), self.relative_scan,
                                                         self.relative_move, self.move_frame_centres,
                                                         self.move_frame_size, self.n_sectors)
        actions = th.stack([move_logits.argmax(dim=-1), scan_logits.argmax(dim=-1)], dim=-1)
        if self.detection_hold:
            actions = apply_detection_hold(x, actions, n_sectors=self.n_sectors,
                                           distance_fields=self.hold_distance_fields,
                                           team_fields=self.hold_team_fields, team_at_most=self.hold_team_at_most)
        return actions

    @classmethod
    def from_policy(cls, policy, agent: int, detection_hold: bool) -> UAVActor:
        """Copy UAV ``agent``'s slices out of a batched policy (``actor_trunk``, branches)."""
        index = agent if policy.actor_trunk.layers[0].weight.shape[0] > 1 else 0
        layers: list[nn.Module] = []
        for module in policy.actor_trunk.layers:
            if isinstance(module, BatchedLinear):
                layers.append(linear(module, index))
            elif isinstance(module, BatchedLayerNorm):
                norm = nn.LayerNorm(module.features, eps=module.eps)
                with th.no_grad():
                    norm.weight.copy_(module.weight[index, 0])
                    norm.bias.copy_(module.bias[index, 0])
                layers.append(norm)
            else:
                layers.append(type(module)())
        ids = policy.agent_ids[agent] if getattr(policy, "agent_id_input", False) else None
        move_frame = ((policy.move_frame_centres.cpu(), policy.move_frame_size.cpu())
                      if getattr(policy, "relative_move", False) else None)
        band_hold = None
        if getattr(policy, "band_hold", None) is not None:
            band_hold = (policy.hold_distance_fields.cpu(), policy.hold_team_fields.cpu(), policy.hold_team_at_most)
        space = policy.observation_space
        return cls(nn.Sequential(*layers), linear(policy.move_branch, index), linear(policy.scan_branch, index),
                   detection_hold, ids, relative_scan=getattr(policy, "relative_scan", False),
                   move_frame=move_frame, band_hold=band_hold,
                   observation_bounds=(th.as_tensor(space.low), th.as_tensor(space.high))).cpu().eval()


class RecurrentUAVActor(UAVActor):
    """One UAV's recurrent actor (docs/model.md §9.7): ``(obs, memory) → (actions, new memory)``.

    ``memory`` is the GRU state, ``(memory_size,)`` or ``(B, memory_size)``; start every episode from
    ``initial_memory()`` (zeros) and feed each step's returned state into the next step."""

    def __init__(self, actor: UAVActor, cell: nn.GRUCell):
        super().__init__(actor.trunk, actor.move, actor.scan, actor.detection_hold, None, actor.relative_scan,
                         (actor.move_frame_centres, actor.move_frame_size) if actor.relative_move else None,
                         (actor.hold_distance_fields, actor.hold_team_fields, actor.hold_team_at_most)
                         if actor.hold_distance_fields.numel() else None,
                         observation_bounds=(actor.observation_low, actor.observation_high))
        self.id_features = actor.id_features
        self.cell = cell
        self.memory_size = cell.hidden_size

    @th.jit.export
    def initial_memory(self) -> th.Tensor:
        return th.zeros(self.memory_size)

    def forward(self, obs: th.Tensor, memory: th.Tensor) -> tuple[th.Tensor, th.Tensor]:  # type: ignore[override]
        self.check_observation(obs)
        single = obs.dim() == 1
        x = obs.float().unsqueeze(0) if single else obs.float()
        state = memory.float().unsqueeze(0) if single else memory.float()
        state = self.cell(self.trunk(self.inputs(x)), state)
        actions = self.act(x, state)
        return (actions.squeeze(0), state.squeeze(0)) if single else (actions, state)

    @classmethod
    def from_recurrent_policy(cls, policy, agent: int) -> RecurrentUAVActor:
        batched = policy.actor_memory
        cell = nn.GRUCell(batched.in_features, batched.hidden_size)
        with th.no_grad():
            cell.weight_ih.copy_(batched.weight_ih[agent].T)
            cell.weight_hh.copy_(batched.weight_hh[agent].T)
            cell.bias_ih.copy_(batched.bias_ih[agent, 0])
            cell.bias_hh.copy_(batched.bias_hh[agent, 0])
        module = cls(UAVActor.from_policy(policy, agent, detection_hold=policy.detection_hold), cell).cpu().eval()
        # The state goes back out every step: without gradients it carries no autograd graph from step to step.
        return module.requires_grad_(False)


def linear(batched, index: int) -> nn.Linear:
    """UAV ``index``'s slice of a :class:`~sb3_murppo.common.networks.per_uav.BatchedLinear` as an ``nn.Linear``."""
    layer = nn.Linear(batched.in_features, batched.out_features)
    with th.no_grad():
        layer.weight.copy_(batched.weight[index].T)
        layer.bias.copy_(batched.bias[index, 0])
    return layer


def uav_actor(policy, agent: int) -> UAVActor:
    """UAV ``agent``'s actor as plain layers: a :class:`RecurrentUAVActor` for a recurrent policy."""
    if getattr(policy, "recurrent_actor", False):
        return RecurrentUAVActor.from_recurrent_policy(policy, agent)
    return UAVActor.from_policy(policy, agent, detection_hold=policy.detection_hold)


def files_of_another_team(folder: str | Path, n_uavs: int) -> list[str]:
    """The per-UAV files in ``folder`` (``uav_<i>.pt``) that an export of ``n_uavs`` UAVs would not replace: an
    earlier export of a larger team's, in UAV order."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    own = {f"uav_{agent}.pt" for agent in range(n_uavs)}
    found = [path.name for path in folder.glob("uav_*.pt") if path.name not in own]
    return sorted(found, key=lambda name: (len(name), name))


def _plain(value: Any) -> Any:
    """A numpy value of the manifest (an option read from an array) as JSON holds it."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise ValueError(f"{MANIFEST} cannot hold a value of type {type(value).__name__}: give numbers, text, lists or "
                     "dicts")


def export_uav_policies(policy, folder: str | Path, n_uavs: int, observation_kwargs: dict | None = None,
                        metadata: dict | None = None) -> list[Path]:
    """Write ``uav_<i>.pt`` (TorchScript) for each UAV and ``manifest.json`` into ``folder``.

    ``observation_kwargs`` (the env options that shaped the observation, ``scan_memory``) go into the manifest
    with the names of the observation floats, so a deployment knows what to feed each file."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"export folder {folder} is a file: give a folder (it is made if missing)")
    others = files_of_another_team(folder, n_uavs)
    if others:  # before any file is written: the folder is left as it was
        raise ValueError(f"export folder {folder} holds {' and '.join(others)}, which a team of {n_uavs} does not "
                         f"write (uav_0.pt..uav_{n_uavs - 1}.pt): left there they would pass for part of this "
                         "export; give another folder, or remove them")
    observation_kwargs = dict(observation_kwargs or {})
    recurrent = bool(getattr(policy, "recurrent_actor", False))
    nvec = [int(n) for n in policy.action_space.nvec]
    n_sectors = n_sectors_of(nvec)
    manifest = {"n_uavs": n_uavs, "files": [f"uav_{agent}.pt" for agent in range(n_uavs)],
                "observation_size": int(policy.observation_space.shape[0]),
                "observation": list(observation_names(**{**complete_observation_kwargs(observation_kwargs),
                                                         "n_sectors": n_sectors})),
                "observation_kwargs": observation_kwargs,
                "action_nvec": nvec,
                "action": ["move (0 hover, 1..8 heading (k-1)*45 deg)",
                           f"scan (0 off, 1..{n_sectors} heading (s-1)*{360 / n_sectors:g} deg)"],
                "detection_hold": bool(policy.detection_hold),
                "band_hold": (None if getattr(policy, "band_hold", None) is None else list(policy.band_hold)),
                "relative_scan": bool(getattr(policy, "relative_scan", False)),
                "relative_move": bool(getattr(policy, "relative_move", False)),
                "recurrent_actor": recurrent,
                **({"memory_size": int(policy.memory_size),
                    "memory": "call module(obs, memory) -> (actions, memory); start each episode from "
                              "module.initial_memory()"} if recurrent else {}),
                **({"key_area_centres": policy.key_area_centres, "map_size": list(policy.map_size)}
                   if getattr(policy, "relative_move", False) else {}), **(metadata or {})}
    # the manifest's text before any file is written: a value JSON cannot hold leaves the folder as it was
    text = json.dumps(manifest, indent=2, default=_plain)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for agent in range(n_uavs):
        module = th.jit.script(uav_actor(policy, agent))
        path = folder / f"uav_{agent}.pt"
        atomic_write(path, lambda partial, module=module: module.save(str(partial)))
        paths.append(path)
    atomic_write(folder / MANIFEST, lambda partial: partial.write_text(text))
    return paths


def read_manifest(folder: str | Path) -> dict:
    """The manifest of an export folder, or a one-line ``ValueError`` naming the folder: none there, not JSON, or
    not one that :func:`export_uav_policies` wrote."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{folder}: not a folder of exported UAV files (its {MANIFEST} cannot be read: "
                         f"{type(error).__name__})") from None
    if not isinstance(manifest, dict) or not set(MANIFEST_KEYS) <= set(manifest):
        raise ValueError(f"{folder}: its {MANIFEST} is not one export_uav_policies wrote (it needs "
                         f"{', '.join(MANIFEST_KEYS[:-1])} and {MANIFEST_KEYS[-1]})")
    return manifest


class ExportedTeam:
    """A team played by its exported files alone, as a deployment runs them: ``manifest.json`` and the
    ``uav_<i>.pt`` files of :func:`export_uav_policies`, loaded with ``torch.jit.load`` (no SB3, no model zip).

    ``observations dict -> actions dict`` for ``agents`` (the env's ``possible_agents``, UAV i's file for the i-th),
    as :func:`sb3_murppo.evaluation.episodes.run_episode` calls a policy. A recurrent file's GRU state goes from
    step to step, from ``initial_memory()`` at each episode's start (:meth:`reset`)."""

    def __init__(self, folder: str | Path, agents: Sequence[str]):
        folder = Path(folder)
        manifest = read_manifest(folder)
        files = [folder / name for name in manifest["files"]]
        if len(files) != len(agents):
            raise ValueError(f"{folder}: files for a team of n_uavs={len(files)} UAVs; the env has "
                             f"n_uavs={len(agents)}")
        self.agents = list(agents)
        self.modules = []
        for path in files:
            try:
                self.modules.append(th.jit.load(str(path)))
            except (OSError, RuntimeError, ValueError) as error:  # missing, cut short, or not TorchScript
                raise ValueError(f"{path}: not a TorchScript file of export_uav_policies "
                                 f"({type(error).__name__}: {message_line(error)})") from None
        self.recurrent = bool(manifest.get("recurrent_actor", False))
        self.memory: list[th.Tensor] = []
        self.reset()

    def reset(self) -> None:
        """A new episode: every recurrent file's state back to its ``initial_memory()``."""
        self.memory = [module.initial_memory() for module in self.modules] if self.recurrent else []

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = {}
        with th.no_grad():
            for index, (agent, module) in enumerate(zip(self.agents, self.modules)):
                observation = th.as_tensor(observations[agent])
                if self.recurrent:
                    action, self.memory[index] = module(observation, self.memory[index])
                else:
                    action = module(observation)
                actions[agent] = action.numpy()
        return actions
