"""Layers holding one independent set of weights per UAV, evaluated for all UAVs at once.

Inputs are agent-major tensors ``(m, B, features)``. A :class:`BatchedLinear` is ``m``
separate ``nn.Linear`` layers stacked on a leading agent dimension and applied with one
``torch.baddbmm`` (docs/model.md §9: no parameters shared, and no Python loop over
models, so the cost per UAV stays flat as m grows). Because every weight row belongs to
exactly one UAV and the optimizer (Adam) is elementwise, training the stack is
training ``m`` networks independently.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch as th
from torch import nn
from torch.nn import functional as F

ALLOCATION_ALIGNMENT = 64
"""Bytes to which torch's CPU allocator aligns a new tensor's data (c10's ``gAlignment``)."""


def _as_allocated(tensor: th.Tensor) -> th.Tensor:
    """``tensor``, or a copy of it in memory of its own where its data does not start as a new tensor's would.

    MKL's products round by where the operands lie, not only by their shape: a (1, 10, 9) gradient 360 bytes
    into its storage gives other floats than the same numbers in a new tensor (AMD EPYC, torch 2.13). A run's
    rows of a stacked tensor start at such offsets, where its lone run's tensors are new ones."""
    if tensor.data_ptr() % ALLOCATION_ALIGNMENT == 0:
        return tensor
    return tensor.clone()


class _RunsJoined(th.autograd.Function):
    """``torch.cat`` of the runs' products whose backward hands each run its gradient in memory of its own
    (:func:`_as_allocated`), as its lone run's product gets it, instead of views into the stack's gradient."""

    @staticmethod
    def forward(ctx, *parts: th.Tensor) -> th.Tensor:
        ctx.sizes = [part.shape[0] for part in parts]
        return th.cat(parts)

    @staticmethod
    def backward(ctx, gradient: th.Tensor) -> tuple[th.Tensor, ...]:
        return tuple(_as_allocated(part) for part in gradient.split(ctx.sizes))


def product_by_runs(bias: th.Tensor, x: th.Tensor, weight: th.Tensor, run_sizes: tuple[int, ...]) -> th.Tensor:
    """``baddbmm(bias, x, weight)`` taken run by run: one product per block of ``run_sizes`` rows, each on
    operands and (backward) a gradient that start where a new tensor's data would (:func:`_as_allocated`)."""
    return _RunsJoined.apply(*[th.baddbmm(*(_as_allocated(part) for part in parts))
                               for parts in zip(bias.split(run_sizes), x.split(run_sizes), weight.split(run_sizes))])


def layout(tensor: th.Tensor) -> tuple:
    """What picks a kernel for ``tensor`` and how it rounds, besides its numbers: shape, strides, dtype,
    device, where its data starts against the allocator's alignment (:data:`ALLOCATION_ALIGNMENT`) and torch's
    thread count (MKL splits a product by it)."""
    return (tuple(tensor.shape), tensor.stride(), tensor.dtype, tensor.device,
            tensor.data_ptr() % ALLOCATION_ALIGNMENT, th.get_num_threads())


def probe_draws(device: th.device | str) -> Callable[[th.Tensor], th.Tensor]:
    """A probe's random numbers: each call gives standard normal numbers in a tensor of its argument's
    :func:`layout` (a kernel is picked by the layout, so the probe must have the layout of the tensors it
    answers for, its data as far from an aligned start), from a generator of the probe's own, so no run's
    draws move."""
    generator = th.Generator(device=device).manual_seed(0)

    def draw(like: th.Tensor) -> th.Tensor:
        offset = like.data_ptr() % ALLOCATION_ALIGNMENT // like.element_size()
        span = 1 + sum((size - 1) * stride for size, stride in zip(like.shape, like.stride())) if like.numel() else 0
        storage = th.empty(offset + span, dtype=like.dtype, device=like.device).normal_(generator=generator)
        return storage.as_strided(like.shape, like.stride(), offset)

    return draw


PROBE_ROUNDS = 64
"""How many sets of random numbers a probe of an elementwise kernel or a reduction tries. A kernel is picked
by the shape and layout, never by the numbers, but two kernels that round differently give different floats
only for some numbers: at an element that Adam's fused kernel steps in a vector lane one way and in its
tail the other, about one set in four differs (AMD EPYC, a (4, 1, 9) bias), so a single set passed such a
shape by chance. 64 sets leave a chance of about 1e-8 for such an element."""

PRODUCT_PROBE_ROUNDS = 2
"""The sets a product's probe tries. Two product kernels part at nearly every output element, each a sum of
many terms (50 sets of 50 in the closest case seen, a (1, 10, 9) gradient that MKL multiplies otherwise at an
offset), and a set costs a whole forward and backward pass of the product (64 sets: about 5 s for the
learned configuration's stack of 3)."""


def probe_agrees(device: th.device | str, agrees: Callable[[Callable[[th.Tensor], th.Tensor]], bool],
                 rounds: int | None = None) -> bool:
    """Whether ``agrees(draw)`` holds for each of ``rounds`` (:data:`PROBE_ROUNDS`) sets of :func:`probe_draws`
    numbers."""
    draw = probe_draws(device)
    return all(agrees(draw) for _ in range(PROBE_ROUNDS if rounds is None else rounds))


_ONE_PRODUCT_IS_EXACT: dict[tuple, bool] = {}


def one_product_is_exact(bias: th.Tensor, x: th.Tensor, weight: th.Tensor, run_sizes: tuple[int, ...]) -> bool:
    """Whether one batched product over all runs' rows gives each run's rows the floats of its own product,
    forward and backward, for this shape and layout on this machine (tried once per shape, then kept).

    A BLAS library chooses its kernel by the call's shape, the batch count included (MKL on an AVX2
    machine does for an output of 9 columns and a few rows), never by the numbers, and two kernels
    round differently. So products of random numbers of the same shape and strides, taken both ways
    with the same output gradient (:func:`probe_agrees`: :data:`PRODUCT_PROBE_ROUNDS` sets), answer for every
    product of that shape.
    """
    key = (layout(bias), layout(x), layout(weight), run_sizes)
    exact = _ONE_PRODUCT_IS_EXACT.get(key)
    if exact is None:
        def agrees(draw: Callable[[th.Tensor], th.Tensor]) -> bool:
            inputs = (draw(bias), draw(x), draw(weight))
            output_gradient = None
            results = []
            with th.enable_grad():
                for product in (th.baddbmm, lambda *parts: product_by_runs(*parts, run_sizes)):
                    leaves = [tensor.detach().clone().requires_grad_() for tensor in inputs]
                    output = product(*leaves)
                    if output_gradient is None:
                        output_gradient = draw(output)
                    output.backward(output_gradient)
                    results.append([output.detach(), *(leaf.grad for leaf in leaves)])
            return all(th.equal(one, by_runs) for one, by_runs in zip(*results))

        exact = _ONE_PRODUCT_IS_EXACT[key] = probe_agrees(x.device, agrees, PRODUCT_PROBE_ROUNDS)
    return exact


class BatchedLinear(nn.Module):
    """``m`` independent affine maps ``y_i = x_i W_i + b_i``; weight (m, in, out), bias (m, 1, out).

    ``run_sizes`` (None: one product for all rows) is set on the networks of a seed stack
    (:mod:`sb3_murppo.common.learning.stacked_seeds`): how many rows each run has, in consecutive blocks. Where one
    product over all rows would round a run's rows otherwise than the run's own product
    (:func:`one_product_is_exact`), the product is taken run by run, at the lone run's batch count, so
    each run's floats are its lone run's.
    """

    run_sizes: tuple[int, ...] | None = None

    def __init__(self, n_uavs: int, in_features: int, out_features: int, gain: float = math.sqrt(2.0)):
        super().__init__()
        self.n_uavs, self.in_features, self.out_features = n_uavs, in_features, out_features
        self.weight = nn.Parameter(th.empty(n_uavs, in_features, out_features))
        self.bias = nn.Parameter(th.zeros(n_uavs, 1, out_features))
        self.reset_parameters(gain)

    def reset_parameters(self, gain: float) -> None:
        """Orthogonal init per UAV with ``gain``, zero bias (SB3's ``ortho_init``)."""
        with th.no_grad():
            for i in range(self.n_uavs):  # once at construction: a loop is fine here
                weight = th.empty(self.out_features, self.in_features)  # nn.Linear's layout
                nn.init.orthogonal_(weight, gain=gain)
                self.weight[i].copy_(weight.T)
            self.bias.zero_()

    def forward(self, x: th.Tensor) -> th.Tensor:
        if self.out_features == 1:
            # A single output column: bmm's backward takes a different (gemv) kernel per batch count,
            # which changes float rounding with m; a product and sum keeps each UAV's gradient
            # bit-identical whatever the team size (tests/test_murppo.py checks this).
            return (x * self.weight.transpose(1, 2)).sum(dim=-1, keepdim=True) + self.bias
        if self.run_sizes is not None and not one_product_is_exact(self.bias, x, self.weight, self.run_sizes):
            return product_by_runs(self.bias, x, self.weight, self.run_sizes)
        return th.baddbmm(self.bias, x, self.weight)

    def extra_repr(self) -> str:
        return f"n_uavs={self.n_uavs}, in_features={self.in_features}, out_features={self.out_features}"


class BatchedLayerNorm(nn.Module):
    """LayerNorm over the feature dimension with a separate affine transform per UAV."""

    def __init__(self, n_uavs: int, features: int, eps: float = 1e-5):
        super().__init__()
        self.features, self.eps = features, eps
        self.weight = nn.Parameter(th.ones(n_uavs, 1, features))
        self.bias = nn.Parameter(th.zeros(n_uavs, 1, features))

    def forward(self, x: th.Tensor) -> th.Tensor:
        # bias + normalized · weight in one kernel (``F.layer_norm`` takes only one affine shared by the batch)
        return th.addcmul(self.bias, F.layer_norm(x, (self.features,), eps=self.eps), self.weight)


class BatchedTrunk(nn.Module):
    """``(Linear → LayerNorm → activation) × len(sizes)`` per UAV (Figures 3 and 4 of the paper)."""

    def __init__(self, n_uavs: int, in_features: int, sizes: list[int], activation_fn: type[nn.Module]):
        super().__init__()
        layers: list[nn.Module] = []
        last = in_features
        for size in sizes:
            layers += [BatchedLinear(n_uavs, last, size), BatchedLayerNorm(n_uavs, size), activation_fn()]
            last = size
        self.layers = nn.Sequential(*layers)
        self.out_features = last

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.layers(x)


_ROW_NORMS_ARE_EXACT: dict[tuple, bool] = {}


def _slice_norms(gradient: th.Tensor) -> th.Tensor:
    """The 2-norm of each UAV's slice of ``gradient``, slice by slice: ``torch._foreach_norm``, the kernel
    ``torch.nn.utils.get_total_norm`` uses on a UAV's own tensors."""
    return th.stack(th._foreach_norm(list(gradient.unbind(0)), 2.0))


def _row_norms(gradient: th.Tensor) -> th.Tensor:
    """The 2-norm of each UAV's slice of ``gradient``, in one row-wise reduction."""
    return th.linalg.vector_norm(gradient.reshape(gradient.shape[0], -1), 2.0, dim=1)


def row_norms_are_exact(gradient: th.Tensor) -> bool:
    """Whether one row-wise norm gives every UAV's slice of ``gradient`` the floats of that slice's own norm
    (:func:`_slice_norms`), for this shape and layout on this machine (tried once per shape, then kept).

    A reduction's order is set by the tensor's shape and layout, never by its numbers, so random numbers of
    the same shape and strides (:func:`probe_agrees`) answer for every gradient of that shape, as they answer
    for a product in :func:`one_product_is_exact`.
    """
    key = layout(gradient)
    exact = _ROW_NORMS_ARE_EXACT.get(key)
    if exact is None:
        def agrees(draw: Callable[[th.Tensor], th.Tensor]) -> bool:
            probe = draw(gradient)
            return th.equal(_row_norms(probe), _slice_norms(probe))

        exact = _ROW_NORMS_ARE_EXACT[key] = probe_agrees(gradient.device, agrees)
    return exact


def clip_grad_norm_per_agent(parameters: list[nn.Parameter], max_norm: float) -> th.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` applied to each UAV's own parameters separately.

    Each parameter's leading dimension is the agent. UAV i's norm is computed the way
    ``torch.nn.utils.get_total_norm`` does it (the 2-norm of the per-tensor 2-norms of its own
    gradient slices), so it is bit-identical whatever the team size: a single norm over a
    whole (m, ·) row would be a long reduction whose rounding depends on m. Each tensor's slice norms
    come from one row-wise norm where it gives each slice the floats of ``torch._foreach_norm`` (the kernel
    ``get_total_norm`` uses; :func:`row_norms_are_exact`), else from ``_foreach_norm`` over the slices; the
    per-UAV totals from one row-wise norm of the short (m, n_tensors) table, and the clip is one broadcast
    multiply per parameter, ``g · min(max_norm / (norm + 1e-6), 1)`` as in ``clip_grads_with_norm_``.
    Returns the per-UAV norms before clipping.
    """
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return th.zeros(0)
    n_uavs = grads[0].shape[0]
    # one row-wise reduction per tensor (22 for a MURPPO policy) instead of one call per UAV and tensor (22·m)
    slice_norms = th.stack([_row_norms(g) if row_norms_are_exact(g) else _slice_norms(g) for g in grads], dim=1)
    norms = th.linalg.vector_norm(slice_norms, 2.0, dim=1)
    clip_coef = th.clamp(max_norm / (norms + 1e-6), max=1.0)
    with th.no_grad():
        for g in grads:
            g.mul_(clip_coef.view(n_uavs, *([1] * (g.dim() - 1))))
    return norms


class BatchedGRUCell(nn.Module):
    """``m`` independent ``nn.GRUCell``\\ s, evaluated at once: x (m, B, in), h (m, B, hidden) → h' (m, B, hidden).

    The equations, gate order (reset, update, new) and initialisation (uniform ±1/√hidden) are
    ``torch.nn.GRUCell``'s, so UAV i's slices are an ``nn.GRUCell``'s weights, transposed
    (:mod:`sb3_murppo.common.model_files.export` copies them into one). Written out rather than a stack of
    ``nn.GRUCell`` modules for the reason of :class:`BatchedLinear`: one ``baddbmm`` per
    product for the whole team instead of a Python loop over UAVs.
    """

    def __init__(self, n_uavs: int, in_features: int, hidden_size: int):
        super().__init__()
        self.n_uavs, self.in_features, self.hidden_size = n_uavs, in_features, hidden_size
        self.weight_ih = nn.Parameter(th.empty(n_uavs, in_features, 3 * hidden_size))
        self.weight_hh = nn.Parameter(th.empty(n_uavs, hidden_size, 3 * hidden_size))
        self.bias_ih = nn.Parameter(th.empty(n_uavs, 1, 3 * hidden_size))
        self.bias_hh = nn.Parameter(th.empty(n_uavs, 1, 3 * hidden_size))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        bound = 1.0 / math.sqrt(self.hidden_size)
        with th.no_grad():
            for parameter in self.parameters():
                parameter.uniform_(-bound, bound)

    def forward(self, x: th.Tensor, hidden: th.Tensor) -> th.Tensor:
        input_gates = th.baddbmm(self.bias_ih, x, self.weight_ih).chunk(3, dim=-1)
        hidden_gates = th.baddbmm(self.bias_hh, hidden, self.weight_hh).chunk(3, dim=-1)
        reset = th.sigmoid(input_gates[0] + hidden_gates[0])
        update = th.sigmoid(input_gates[1] + hidden_gates[1])
        new = th.tanh(input_gates[2] + reset * hidden_gates[2])
        return th.lerp(new, hidden, update)  # (1 − z) · n + z · h

    def extra_repr(self) -> str:
        return f"n_uavs={self.n_uavs}, in_features={self.in_features}, hidden_size={self.hidden_size}"
