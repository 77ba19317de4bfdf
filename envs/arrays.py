"""One array vocabulary for numpy and torch, so that the world (``envs.world``) and its pure functions are one
model on either library: the numpy world on the CPU, or a torch world on a torch device (a GPU).

A function that takes arrays asks ``xp = namespace(*arrays)`` and calls numpy's names on it. For numpy arrays
(and Python numbers) ``xp`` is the ``numpy`` module itself, so the numpy world calls exactly what it called
before. For torch tensors it is a :class:`TorchNamespace`, which answers numpy's names with torch's functions,
float64 by default as numpy is (torch's own default is float32), on the tensors' device.

Why not the array API standard through ``array-api-compat``: its names differ from numpy's (``atan2``,
``concat``, ``astype`` as a function), so the numpy world's calls would change, and these few differences
are cheaper to bridge here than every call site there.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np

TORCH_MODULE = "torch"


_TORCH_TYPES: dict[type, bool] = {np.ndarray: False, float: False, int: False, bool: False}
"""Is a type torch's? Cached per type: the world asks for every array of every step, and a dict lookup costs
less than reading the type's module name each time."""


def is_torch(value: Any) -> bool:
    """Is ``value`` a torch tensor (without importing torch)?"""
    kind = type(value)
    known = _TORCH_TYPES.get(kind)
    if known is None:
        known = _TORCH_TYPES[kind] = kind.__module__.split(".", 1)[0] == TORCH_MODULE
    return known


def namespace(*arrays: Any):
    """``numpy`` for numpy arrays and numbers, a :class:`TorchNamespace` on the device of the first tensor."""
    for value in arrays:
        if is_torch(value):
            return TorchNamespace.on(value.device)
    return np


def world_namespace(device, field: str = "device") -> Any:
    """The namespace of a world's state: ``numpy`` for ``device=None``, else torch on that device (any form
    ``torch.device`` takes: ``"cpu"``, ``"cuda"``, ``"cuda:1"``); an error names ``field``."""
    if device is None:
        return np
    import torch

    allowed = "allowed are None (numpy) or a torch device this machine has (\"cpu\", \"cuda\", \"cuda:0\", ...)"
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"{field}={device!r} is invalid: not a torch device; {allowed}") from None
    if cpu_with_index(resolved):
        raise ValueError(f"{field}={device!r} is invalid: {CPU_TAKES_NO_INDEX}; {allowed}")
    try:
        torch.zeros(1, device=resolved)
    except (RuntimeError, AssertionError):
        raise ValueError(f"{field}={device!r} is invalid: this machine has no such device; {allowed}") from None
    return TorchNamespace.on(resolved)


CPU_TAKES_NO_INDEX = "the CPU takes no index: torch's threads use every core"
"""Why ``"cpu:3"`` is refused: torch takes the index and ignores it, so a run looks pinned to a core and is not."""


def cpu_with_index(device) -> bool:
    """Is this ``torch.device`` the CPU with an index (``cpu:0``, ``cpu:3``), which torch ignores?"""
    return device.type == "cpu" and device.index is not None


def to_numpy(value: Any) -> Any:
    """A torch tensor as a numpy array (copied to the host); anything else unchanged."""
    return value.detach().cpu().numpy() if is_torch(value) else value


def astype(value, dtype):
    """``value`` converted to ``dtype`` (a numpy dtype or the namespace's): ``ndarray.astype`` or ``Tensor.to``."""
    return value.to(dtype) if is_torch(value) else value.astype(dtype)


def copy(value):
    """A copy of an array: ``ndarray.copy`` or ``Tensor.clone``."""
    return value.clone() if is_torch(value) else value.copy()


def transposed(value):
    """A 2-D array's transpose as a C-contiguous array (so that element-wise loops run along its last axis)."""
    return value.T.contiguous() if is_torch(value) else np.ascontiguousarray(value.T)


class TorchNamespace:
    """numpy's names, answered with torch on one device (float64 unless a dtype is given). Only the names the
    world uses are bridged; any other attribute is torch's own."""

    _cache: dict[str, TorchNamespace] = {}

    def __init__(self, device):
        import torch

        self.torch = torch
        self.device = device
        self.float64, self.float32, self.int64, self.bool_, self.uint8 = (
            torch.float64, torch.float32, torch.int64, torch.bool, torch.uint8)
        self.nan, self.inf, self.pi = math.nan, math.inf, math.pi
        self.ndarray = torch.Tensor
        self._constants: dict[int, tuple[np.ndarray, Any]] = {}

    @classmethod
    def on(cls, device) -> TorchNamespace:
        key = str(device)
        if key not in cls._cache:
            cls._cache[key] = cls(device)
        return cls._cache[key]

    def __getattr__(self, name: str):
        return getattr(self.torch, name)

    # ------------------------------------------------------------ construction
    def _dtype(self, dtype, value=0.0):
        if dtype is not None:
            return {np.float64: self.float64, np.float32: self.float32, np.int64: self.int64, bool: self.bool_,
                    np.bool_: self.bool_, float: self.float64, int: self.int64, np.uint8: self.uint8}.get(dtype, dtype)
        if isinstance(value, bool):
            return self.bool_
        return self.int64 if isinstance(value, int) else self.float64

    def asarray(self, value, dtype=None):
        torch = self.torch
        if isinstance(value, torch.Tensor):
            return value.to(device=self.device, dtype=self._dtype(dtype) if dtype is not None else value.dtype)
        array = np.asarray(value)
        if not array.flags.writeable:  # torch shares the memory of what it converts: a read-only constant is copied
            array = array.copy()
        if dtype is None and array.dtype.kind == "f":
            dtype = self.float64
        return torch.as_tensor(array, dtype=None if dtype is None else self._dtype(dtype), device=self.device)

    def full(self, shape, value, dtype=None):
        return self.torch.full(tuple(np.atleast_1d(shape)) if not isinstance(shape, tuple) else shape, value,
                               dtype=self._dtype(dtype, value), device=self.device)

    def zeros(self, shape, dtype=None):
        return self.torch.zeros(shape, dtype=self._dtype(dtype), device=self.device)

    def empty(self, shape, dtype=None):
        return self.torch.empty(shape, dtype=self._dtype(dtype), device=self.device)

    def ones(self, shape, dtype=None):
        return self.torch.ones(shape, dtype=self._dtype(dtype), device=self.device)

    def arange(self, *args, dtype=None):
        return self.torch.arange(*args, dtype=self._dtype(dtype, 0) if dtype is not None else None,
                                 device=self.device)

    # ------------------------------------------------------------ element-wise
    def _tensor(self, value, like):
        return value if isinstance(value, self.torch.Tensor) else self.torch.as_tensor(value, dtype=like.dtype,
                                                                                       device=like.device)

    def where(self, condition, a, b):
        torch = self.torch
        if not isinstance(a, torch.Tensor) and not isinstance(b, torch.Tensor):
            a = torch.as_tensor(a, dtype=self._dtype(None, a), device=condition.device)
        return torch.where(condition, a, b)

    def _bound(self, a, b, side: str, both):
        """``both(a, b)`` for two tensors; a tensor and a number: ``clamp`` with the number as ``side``."""
        torch = self.torch
        if not isinstance(b, torch.Tensor):
            return torch.clamp(a, **{side: b})
        if not isinstance(a, torch.Tensor):
            return torch.clamp(b, **{side: a})
        return both(a, b)

    def minimum(self, a, b):
        return self._bound(a, b, "max", self.torch.minimum)

    def maximum(self, a, b):
        return self._bound(a, b, "min", self.torch.maximum)

    def hypot(self, a, b):
        if not isinstance(a, self.torch.Tensor):
            a = self._tensor(a, b)
        return self.torch.hypot(a, self._tensor(b, a))

    def subtract(self, a, b):
        return self._tensor(a, b) - b if not isinstance(a, self.torch.Tensor) else a - b

    def flatnonzero(self, value):
        return self.torch.nonzero(value.reshape(-1)).reshape(-1)

    def take_along_axis(self, value, indices, axis):
        return self.torch.take_along_dim(value, indices, dim=axis)

    def array_equal(self, a, b):
        return a.shape == b.shape and bool(self.torch.equal(a, b))

    def moveaxis(self, value, source, destination):
        return self.torch.movedim(value, source, destination)

    def tile(self, value, reps):
        return self.torch.tile(self.asarray(value), reps)

    def amax(self, value, axis):
        return self.torch.amax(value, dim=axis)

    def amin(self, value, axis):
        return self.torch.amin(value, dim=axis)

    def argmax(self, value, axis):
        """The first index of the largest value along ``axis`` (booleans too, as numpy's)."""
        if value.dtype == self.bool_:
            value = value.to(self.uint8)
        return self.torch.argmax(value, dim=axis)

    def argmin(self, value, axis):
        return self.torch.argmin(value, dim=axis)

    def argsort_stable(self, value):
        return self.torch.argsort(value, stable=True)

    def errstate(self, **_):
        """torch raises no floating-point warnings: nothing to silence."""
        return contextlib.nullcontext()

    def constant(self, array: np.ndarray):
        """A module-level numpy constant as a tensor on this device, converted once."""
        key = id(array)
        cached = self._constants.get(key)
        if cached is None or cached[0] is not array:
            cached = self._constants[key] = (array, self.asarray(array))
        return cached[1]

    def fmin_reduce(self, value, axis):
        """numpy's ``fmin.reduce``: the smallest value along ``axis``, NaN only where all are NaN."""
        torch = self.torch
        missing = torch.isnan(value)
        smallest = torch.where(missing, torch.full_like(value, math.inf), value).amin(dim=axis)
        return torch.where(missing.all(dim=axis), torch.full_like(smallest, math.nan), smallest)


def fmin_reduce(xp, value, axis):
    """``numpy.fmin.reduce(value, axis)`` on either library."""
    return np.fmin.reduce(value, axis=axis) if xp is np else xp.fmin_reduce(value, axis)


def filled(xp, shape, value):
    """A new float64 array of ``shape`` holding ``value`` everywhere: ``numpy.full`` without its Python wrapper
    (``empty`` then ``fill``, two C calls), or the namespace's ``full``."""
    if xp is not np:
        return xp.full(shape, value)
    array = np.empty(shape)
    array.fill(value)
    return array


def nonzero_1d(xp, value):
    """The indices of the true entries of a 1-D array: ``numpy.flatnonzero`` without its Python wrapper."""
    return value.nonzero()[0] if xp is np else xp.flatnonzero(value)


def add_reduce(xp, value, axis):
    """``numpy.add.reduce(value, axis)``, the loop of ``numpy.sum`` without its Python wrapper (a few µs a call,
    more than the sum of a few numbers), on either library."""
    return np.add.reduce(value, axis=axis) if xp is np else xp.sum(value, axis=axis)


def max_reduce(xp, value, axis):
    """``numpy.maximum.reduce(value, axis)``, the loop of ``numpy.amax`` without its Python wrapper."""
    return np.maximum.reduce(value, axis=axis) if xp is np else xp.amax(value, axis)


def constant(xp, array: np.ndarray):
    """A module-level numpy constant (a table of angles, say) in namespace ``xp``: itself for numpy."""
    return array if xp is np else xp.constant(array)


def argsort_stable(xp, value):
    """Indices that sort ``value``, equal values in their order (numpy's ``kind="stable"``)."""
    return np.argsort(value, kind="stable") if xp is np else xp.argsort_stable(value)


def repeat(xp, values, counts, axis: int | None = None):
    """Each of ``values`` (1-D, or along ``axis``) ``counts[i]`` (or ``counts``) times in a row, contiguous:
    ``numpy.repeat`` or ``torch.repeat_interleave``."""
    return np.repeat(values, counts, axis=axis) if xp is np else xp.repeat_interleave(values, counts, dim=axis)


def segment_sums(xp, values, starts):
    """The sums (int64) of ``values`` (1-D) over the runs that begin at ``starts`` (increasing, the first 0, none
    empty), the last run to the end: ``numpy.add.reduceat``; torch has no reduceat, so differences of a
    cumulative sum there."""
    if xp is np:
        return np.add.reduceat(values.view(np.uint8) if values.dtype == np.bool_ else values, starts,
                               dtype=np.int64)
    totals = xp.cumsum(xp.asarray(values, dtype=xp.int64), 0)
    ends = xp.cat([starts[1:], xp.asarray([len(values)], dtype=xp.int64)]) - 1
    return totals[ends] - xp.where(starts > 0, totals[xp.maximum(starts - 1, 0)], 0)
