"""Seed stacks in worker processes that even out their load: a stack hands runs to a worker that is idle.

S seeds over P workers are stacks of consecutive seeds, one per worker (``sb3-murppo compare --stack-seeds
--workers P``). Five seeds on two workers are a stack of 3 and a stack of 2: the second finishes first and
its core idles while the first trains its third seed. Here the worker that finished says so, and the
other stack, at its next episode boundary between two iterations, hands half of its runs over
(:meth:`StackedSeeds.learn`'s ``hand_over``, a :class:`~sb3_murppo.common.learning.stacked_seeds.StackPart`
through a queue); the idle worker trains them on (:meth:`StackedSeeds.resume`). Each run is still its
lone run bit for bit: a part carries everything its training goes on from.

:class:`WorkerHandOver` holds the shared state in a ``multiprocessing`` manager's objects, which travel as
task arguments to the workers of a local process pool (``sb3_murppo.engines``' ``local`` engine): the
workers of one machine. :func:`train_sharing_workers` is what each worker runs.

Why no library does this: Ray and the process pool move whole tasks, and a stack's runs can only move
between processes as their whole training state, at a point where the state is complete; the stack
defines both (:mod:`sb3_murppo.common.learning.stacked_seeds`).
"""

from __future__ import annotations

import pickle
import queue
from typing import Any

from sb3_murppo.common.learning.stacked_seeds import StackedSeeds, StackPart

POLL_SECONDS = 0.02
"""How often an idle worker looks for a part handed over, or for the last stack that could still part."""


class WorkerHandOver:
    """The :class:`~sb3_murppo.common.learning.stacked_seeds.HandOver` of the stacks of one set of seeds in
    worker processes (picklable: the manager's proxies reconnect in the worker).

    Shared: how many workers are idle and waiting for runs, how many training stacks could still part (two
    runs or more), and the queue of parts. A stack with two runs or more hands half of them (at least one)
    to an idle worker at an episode boundary with two iterations or more left; the idle worker's token is
    taken when the stack decides, so one idle worker gets one part.

    :param manager: a started ``multiprocessing`` manager (``multiprocessing.get_context("spawn").Manager()``).

    A caller that keeps records of its own per seed (``sb3-murppo compare``: logged rows, time spent) puts
    them in ``part.carried`` in an override of :meth:`send`.
    """

    def __init__(self, manager: Any):
        self._lock = manager.Lock()
        self._idle = manager.Value("i", 0)
        self._can_part = manager.Value("i", 0)
        self._parts = manager.Queue()
        self._drops = False  # this process's stack keeps fewer than two runs after the part it is handing over

    # -------------------------------------------------------- a training stack
    def register(self, stack: StackedSeeds) -> None:
        """``stack`` starts training (it can part if it holds two runs or more)."""
        if len(stack.seeds) >= 2:
            with self._lock:
                self._can_part.value += 1

    def unregister(self, stack: StackedSeeds) -> None:
        """``stack`` finished training."""
        if len(stack.seeds) >= 2:
            with self._lock:
                self._can_part.value -= 1

    def runs_wanted(self, stack: StackedSeeds) -> int:
        runs = len(stack.seeds)
        model = stack.model
        per_iteration = model.n_steps * model.env.num_envs  # the stack's timesteps per iteration
        if runs < 2 or stack.total_timesteps * runs - model.num_timesteps < 2 * per_iteration:
            return 0
        if self._idle.value == 0:  # most boundaries: one read of the shared counter
            return 0
        with self._lock:
            if self._idle.value == 0:
                return 0
            self._idle.value -= 1
        count = runs // 2
        self._drops = runs - count < 2
        return count

    def send(self, part: StackPart) -> None:
        self._parts.put(pickle.dumps(part, protocol=pickle.HIGHEST_PROTOCOL))
        if self._drops:  # after the part is in the queue: an idle worker that sees no stack left finds it
            self._drops = False
            with self._lock:
                self._can_part.value -= 1

    # ----------------------------------------------------------- an idle worker
    def next_part(self) -> StackPart | None:
        """Wait, idle, for a part handed over; None once no training stack can part any more."""
        with self._lock:
            self._idle.value += 1
        while True:
            try:
                return pickle.loads(self._parts.get(timeout=POLL_SECONDS))
            except queue.Empty:
                pass
            with self._lock:
                if self._can_part.value > 0:
                    continue
                try:  # a part sent just before its stack stopped counting
                    return pickle.loads(self._parts.get_nowait())
                except queue.Empty:
                    self._idle.value -= 1
                    return None


def train_sharing_workers(stack: StackedSeeds, total_timesteps: int, hand_over: WorkerHandOver | None,
                          **learn_kwargs: Any) -> list[StackedSeeds]:
    """Train ``stack`` for ``total_timesteps`` per run, handing runs to idle workers through ``hand_over``;
    then, idle, train the parts other workers hand over, until no stack can part. Returns every stack
    trained here, this one first (each ``split()`` gives its runs' models). Without ``hand_over``, just
    ``stack.learn``."""
    if hand_over is None:
        return [stack.learn(total_timesteps, **learn_kwargs)]
    trained = []
    while stack is not None:
        hand_over.register(stack)
        try:
            stack.learn(stack.total_timesteps or total_timesteps, hand_over=hand_over, **learn_kwargs)
        finally:
            hand_over.unregister(stack)
        trained.append(stack)
        part = hand_over.next_part()
        stack = None if part is None else StackedSeeds.resume(part)
    return trained


__all__ = ["POLL_SECONDS", "WorkerHandOver", "train_sharing_workers"]
