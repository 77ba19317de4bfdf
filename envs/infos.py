"""The per-UAV infos of a step, read off the world's arrays (docs/model.md §4, §6-7, §11); one definition for
every view of the env: the ParallelEnv's info dicts and the vector env's per-slot infos.

* ``position``, ``scan``, ``rssi``, ``detected``, ``distance_est``, ``collided``, ``components``: the UAV's;
* ``source_position``, ``localized``, ``estimate``, ``error``, ``degenerate``, ``n_detecting``: its team's;
* ``episode_localization_rate``, ``episode_mean_error``, ``first_localized_step``: the episode so far;
* per emitter, k entries each (docs/model.md §11): ``detected_sources`` and ``source_distances_est`` (the
  UAV's), ``source_positions``, ``localized_sources``, ``source_estimates``, ``source_errors`` and
  ``episode_source_localization_rates`` (the team's).

With one emitter the first three groups are the paper model's. With k > 1 they summarise the bands:
``detected`` is any band, ``distance_est`` the nearest detected emitter's d̂ and ``rssi`` the strongest
reading; ``localized`` means every emitter is localized at this step, and ``error`` is then the emitters' mean
error; ``source_position`` and ``estimate`` are emitter 0's; ``n_detecting`` counts the UAVs that detect
any emitter; ``degenerate`` is any emitter's trilateration.

``rssi`` is None while the sensor is off or the source is outside the beam; ``distance_est``, ``estimate``,
``error`` and ``episode_mean_error`` are None while undefined (None rather than NaN, so that equal episodes
have equal infos).
"""

from __future__ import annotations

import operator
from types import SimpleNamespace
from typing import Any

import numpy as np

from envs.arrays import to_numpy
from envs.rewards import REWARD_COMPONENTS
from envs.world import NO_STEP, World

PAPER_INFO_KEYS = ("position", "scan", "rssi", "detected", "distance_est", "collided", "components",
                   "source_position", "localized", "estimate", "error", "degenerate", "n_detecting",
                   "episode_localization_rate", "episode_mean_error", "first_localized_step")
"""The keys of the one-emitter model, whose values are the paper model's (the env fingerprint hashes these)."""
SOURCE_INFO_KEYS = ("detected_sources", "source_distances_est", "source_positions", "localized_sources",
                    "source_estimates", "source_errors", "episode_source_localization_rates")
"""The per-emitter keys (docs/model.md §11), k entries each."""
INFO_KEYS = PAPER_INFO_KEYS + SOURCE_INFO_KEYS
SNAPSHOT_ARRAYS = ("x", "y", "scan", "collided", "detected", "rssi", "distance_estimate", "components", "sources",
                   "team_estimate", "error", "errors", "localized", "localized_sources", "degenerate",
                   "localized_steps", "source_localized_steps", "error_sum", "first_localized_step")
"""The world's arrays the infos are read from."""
_snapshot_arrays = operator.attrgetter(*SNAPSHOT_ARRAYS)  # all of them in one call, at every step
_INFO_KEY_SET = frozenset(INFO_KEYS)  # SlotInfo asks "an env key?" for every slot at every step


class _Unread:
    """The type of :data:`UNREAD`."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "UNREAD"


UNREAD = _Unread()
"""The one entry a :class:`SlotInfo` holds until it is read, besides the keys set on it: readers of a dict's own
storage that pass over an empty one without asking it for its items (json's C encoder writes ``{}`` for a dict
of size 0) then ask, and the dict fills itself first."""


def _filling(base: type, name: str):
    """``base``'s method ``name`` after ``self._fill()``: for the containers below, which fill themselves on
    first use."""
    method = getattr(base, name)

    def filled(self, *args, **kwargs):
        self._fill()
        return method(self, *args, **kwargs)

    filled.__name__ = name
    return filled


def _optional(value: float) -> float | None:
    return None if value != value else value  # NaN -> None


class StepInfos:
    """The infos of one step of every copy: a snapshot of the world's arrays, read into dicts on demand
    (:meth:`uav_info`, :meth:`copy_infos`), so a step of many copies builds no dict nobody reads.

    The snapshot holds the world's arrays the infos read, which the world replaces at its next step or reset
    and never writes into (``envs.world.REPLACED_STATE``), or copies of the rows of ``copies``; the blocks
    :meth:`uav_info` reads them through are built on its first call."""

    def __init__(self, world: World, copies: np.ndarray | None = None):
        if world.xp is not np:
            world = _HostArrays(world)
        self.max_steps = world.config.max_steps
        self.n_uavs = world.config.n_uavs
        if copies is not None and len(copies) == world.x.shape[0] and (np.diff(copies) == 1).all() and copies[0] == 0:
            copies = None  # every copy in order (a one-copy ParallelEnv, a reset of all copies): no fancy copies
        self.n_copies = world.x.shape[0] if copies is None else len(copies)
        self._n_sources = world.n_sources
        # the world replaces these arrays at its next step or reset, never writing into them
        # (envs.world.REPLACED_STATE), so the snapshot of every copy is the arrays themselves; fancy indexing copies
        arrays = _snapshot_arrays(world)
        self._arrays: tuple[np.ndarray, ...] | None = (arrays if copies is None
                                                       else tuple(array[copies] for array in arrays))
        self._blocks: tuple[np.ndarray, ...] | None = None
        self._teams: dict[int, tuple[dict[str, Any], tuple[tuple, ...]]] = {}

    def _read_blocks(self) -> tuple[np.ndarray, ...]:
        """The snapshot as a (copies, UAVs, 6) float block, the bands' block, the reward terms and two team
        blocks, so that a dict is a few ``tolist`` calls."""
        if self._blocks is None:
            world, self._arrays = SimpleNamespace(**dict(zip(SNAPSHOT_ARRAYS, self._arrays))), None
            detected = world.detected
            # the UAV's summary over the bands: with one band, exactly that band's numbers
            if self._n_sources == 1:
                rssi, distance = world.rssi[:, :, 0], world.distance_estimate[:, :, 0]
            else:
                rssi = np.fmax.reduce(world.rssi, axis=-1)
                distance = np.fmin.reduce(world.distance_estimate, axis=-1)
            self._blocks = (
                np.stack([world.x, world.y, world.scan, rssi, distance,
                          detected.any(axis=-1) + 2 * world.collided], axis=-1),
                np.stack([detected, world.distance_estimate], axis=-1),
                world.components,
                np.concatenate([world.sources[:, 0], world.team_estimate[:, 0], world.error[:, None],
                                world.localized[:, None], world.degenerate.any(axis=1)[:, None],
                                detected.any(axis=-1).sum(axis=1)[:, None], world.localized_steps[:, None],
                                world.error_sum[:, None], world.first_localized_step[:, None]], axis=1),
                np.concatenate([world.sources, world.team_estimate, world.errors[..., None],
                                world.localized_sources[..., None], world.source_localized_steps[..., None]],
                               axis=-1))
        return self._blocks

    def uav_info(self, copy: int, agent: int) -> dict[str, Any]:
        """The info dict of UAV ``agent`` in copy ``copy`` (an index into this snapshot's copies)."""
        uav, uav_bands, components, _, _ = self._read_blocks()
        x, y, scan, rssi, distance, flags = uav[copy, agent].tolist()
        uav_bands = uav_bands[copy, agent].tolist()
        team, (positions, localized_sources, estimates, errors, rates) = self._team_info(copy)
        return {
            "position": (x, y),
            "scan": int(scan),
            "rssi": _optional(rssi),
            "detected": bool(int(flags) & 1),
            "distance_est": _optional(distance),
            "collided": bool(int(flags) & 2),
            "components": dict(zip(REWARD_COMPONENTS, components[copy, agent].tolist())),
            **team,
            "detected_sources": [bool(seen) for seen, _ in uav_bands],
            "source_distances_est": [_optional(d) for _, d in uav_bands],
            # the team's per-emitter entries: a list of its own for every dict (of shared immutable items)
            "source_positions": list(positions),
            "localized_sources": list(localized_sources),
            "source_estimates": list(estimates),
            "source_errors": list(errors),
            "episode_source_localization_rates": list(rates),
        }

    def slot_info(self, slot: int) -> dict[str, Any]:
        """:meth:`uav_info` of a slot ``copy * n_uavs + agent`` of this snapshot."""
        return self.uav_info(*divmod(slot, self.n_uavs))

    def _team_info(self, copy: int) -> tuple[dict[str, Any], tuple[tuple, ...]]:
        """Copy ``copy``'s team entries (the same for its UAVs, read once per copy): the scalar ones in key
        order, and the per-emitter ones as tuples."""
        cached = self._teams.get(copy)
        if cached is None:
            _, _, _, team, team_bands = self._read_blocks()
            (source_x, source_y, estimate_x, estimate_y, error, localized, degenerate, n_detecting,
             localized_steps, error_sum, first) = team[copy].tolist()
            localized_steps = int(localized_steps)
            bands = team_bands[copy].tolist()
            scalars = {
                "source_position": (source_x, source_y),
                "localized": bool(localized),
                "estimate": (estimate_x, estimate_y) if bands[0][5] else None,
                "error": _optional(error),
                "degenerate": bool(degenerate),
                "n_detecting": int(n_detecting),
                # docs/model.md §4: the rate (1/T) Σ I(t), the mean error over the localized steps so far
                "episode_localization_rate": localized_steps / self.max_steps,
                "episode_mean_error": error_sum / localized_steps if localized_steps else None,
                "first_localized_step": None if first == NO_STEP else int(first),
            }
            per_emitter = (tuple((sx, sy) for sx, sy, *_ in bands), tuple(bool(band[5]) for band in bands),
                           tuple((band[2], band[3]) if band[5] else None for band in bands),
                           tuple(_optional(band[4]) for band in bands),
                           tuple(int(band[6]) / self.max_steps for band in bands))
            cached = self._teams[copy] = (scalars, per_emitter)
        return cached

    def copy_infos(self, copy: int, agents: list[str]) -> dict[str, dict[str, Any]]:
        """``{agent name: info}`` of one copy, as the ParallelEnv returns them: :class:`SlotInfo` dicts, which
        read themselves on first use (a training loop that reads no info builds none)."""
        return {name: SlotInfo(self, copy, i) for i, name in enumerate(agents)}

    def slot_infos(self) -> SlotInfos:
        """One :class:`SlotInfo` per slot (copy-major, as the vector env's slots), in a list that makes them on
        first use (:class:`SlotInfos`)."""
        infos = list.__new__(SlotInfos)
        infos._source = self
        return infos

    def make_slot_infos(self) -> list[SlotInfo]:
        """The :class:`SlotInfo` of every slot, copy-major."""
        new = dict.__new__  # no __init__ call: this runs for every slot of a step whose infos are read
        infos = []
        append = infos.append
        for slot in range(self.n_copies * self.n_uavs):
            info = new(SlotInfo)
            dict.__setitem__(info, UNREAD, None)
            info._source = self
            info._slot = slot
            append(info)
        return infos


class SlotInfos(list):
    """The vector env's infos of one step: a list of one :class:`SlotInfo` per slot, made on first use.

    A step of 256 copies has 768 slots, and SB3's ``VecEnv`` API returns one dict per slot; a training loop
    reads them only where an episode ended (one step in T). Making 768 objects at every other step, and
    the garbage collector's passes over them, were a large part of the batched step (docs/benchmarks.md,
    the full passes of the last release's rows). Until it is used, this list holds nothing and knows its
    length; its first use of any kind (an index, a loop, a comparison, a write, ``repr``) fills it with the
    step's dicts, and from then on it is a plain list of them. ``len`` alone does not fill it.
    """

    __slots__ = ("_source",)

    def __init__(self, *args):  # a list of given items (the vector env makes its lists without __init__)
        super().__init__(*args)
        self._source = None

    def _fill(self) -> None:
        source = self._source
        if source is not None:
            self._source = None
            list.extend(self, source.make_slot_infos())

    def __len__(self) -> int:
        source = self._source
        return source.n_copies * source.n_uavs if source is not None else list.__len__(self)

    for _name in ("__getitem__", "__setitem__", "__delitem__", "__iter__", "__reversed__", "__contains__", "__eq__",
                  "__ne__", "__lt__", "__le__", "__gt__", "__ge__", "__repr__", "__add__", "__mul__", "__rmul__",
                  "__iadd__", "__imul__", "append", "extend", "insert", "pop", "remove", "clear", "index", "count",
                  "sort", "reverse", "copy"):
        locals()[_name] = _filling(list, _name)
    del _name

    def __radd__(self, other):  # plain + this: list's own concatenation would read the unfilled storage
        self._fill()
        if not isinstance(other, list):
            return NotImplemented
        return list(other) + list.copy(self)

    def __reduce__(self):
        return list, (list(self),)

    __hash__ = None


class _HostArrays:
    """The arrays :class:`StepInfos` reads, off a torch world's device (copied there, a view of a CPU tensor)."""

    def __init__(self, world: World):
        self.config, self.n_sources = world.config, world.n_sources
        for name in SNAPSHOT_ARRAYS:
            setattr(self, name, to_numpy(getattr(world, name)))


class SlotInfo(dict):
    """A UAV's info dict (a vector env slot's, or a ParallelEnv agent's) that reads itself from its step's
    :class:`StepInfos` on first use.

    SB3 touches every slot's info each step (``info.get("episode")``), but reads the env's keys only where
    an episode ended; building all the dicts of 256 copies would cost more than the batched step itself.
    It behaves as the dict :meth:`StepInfos.uav_info` returns (every read, write, copy, pickle or ``json.dumps``
    fills it first); a ``get`` of a key the env never sets answers without filling. Until it is read, its own
    storage holds the keys set on it and :data:`UNREAD`.
    """

    __slots__ = ("_source", "_slot")

    def __init__(self, source: StepInfos, copy: int, agent: int):
        dict.__setitem__(self, UNREAD, None)
        self._source: StepInfos | None = source
        self._slot = copy * source.n_uavs + agent

    def _fill(self) -> None:
        if self._source is not None:
            source, self._source = self._source, None
            own = self._set_items()
            dict.clear(self)
            dict.update(self, source.slot_info(self._slot))
            dict.update(self, own)

    def _set_items(self) -> dict:
        """The keys set on this dict while it was not read yet (its storage less :data:`UNREAD`)."""
        return {key: value for key, value in dict.items(self) if key is not UNREAD}

    def get(self, key, default=None):
        if self._source is not None and key not in _INFO_KEY_SET and not dict.__contains__(self, key):
            return default
        self._fill()
        return dict.get(self, key, default)

    for _name in ("__getitem__", "__contains__", "__iter__", "__len__", "__eq__", "__ne__", "__repr__", "keys",
                  "values", "items", "pop", "popitem", "setdefault", "update", "__delitem__", "__or__", "__ior__"):
        locals()[_name] = _filling(dict, _name)
    del _name

    def __setitem__(self, key, value) -> None:
        if self._source is not None and key not in _INFO_KEY_SET:
            dict.__setitem__(self, key, value)  # kept over the env's keys when it fills
            return
        self._fill()
        dict.__setitem__(self, key, value)

    def copy(self) -> dict:
        if self._source is not None:  # a copy of a dict not read yet: the env's keys, then the keys set on it
            filled = self._source.slot_info(self._slot)
            filled.update(self._set_items())
            return filled
        return dict(dict.items(self))

    __copy__ = copy

    def unread_copy(self) -> SlotInfo | dict:
        """A copy that reads itself on first use too, if this dict is not read yet (else :meth:`copy`): what
        ``VecMonitor`` copies at every episode end, so that the ended slots nobody reads build no dict."""
        if self._source is None:
            return self.copy()
        twin = dict.__new__(SlotInfo)
        dict.update(twin, dict.items(self))
        twin._source, twin._slot = self._source, self._slot
        return twin

    def __reduce__(self):
        return dict, (self.copy(),)

    __hash__ = None
