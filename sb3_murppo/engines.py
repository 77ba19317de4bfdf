"""Where a batch of independent tasks runs: a local process pool (the default) or a Ray cluster.

``sb3-murppo compare`` (every training run and every final evaluation) and ``sb3-murppo evaluate``
(every cell × policy of the protocol) hand their work here as :class:`Task` objects: a picklable
function, its arguments and a name to report it by. Both engines run the same functions on the same
arguments, and each task seeds its own random generators, so the results do not depend on the engine
or on which worker ran a task; only timings do.

* ``local``: a ``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes; needs nothing extra.
* ``ray``: one Ray task per :class:`Task`, declaring one CPU (and ``num_gpus``); ``address`` (or the
  ``RAY_ADDRESS`` variable) joins a running cluster, ``ray start --head`` style; without either a local
  Ray instance with ``workers`` CPUs is started and shut down at the end. Where the caller already
  called ``ray.init`` (a notebook, a test, or :func:`engine_session`, which ``compare`` holds around its
  training runs and its evaluation), that instance is used and left running. Ray is an optional
  dependency: ``pip install "sb3-murppo[distributed]"``.

We write no scheduler: retries are the engines' own (Ray's ``max_retries`` and ``retry_exceptions``;
for the pool, a resubmission, on a fresh pool where a worker process died). A task that failed
``1 + retries`` times is reported by name (:attr:`Outcome.error`) and the others go on.
"""

from __future__ import annotations

import contextlib
import os
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from envs.config import message_line

ENGINES = ("local", "ray")
RAY_INSTALL_HINT = 'the ray engine needs Ray: pip install "sb3-murppo[distributed]" (or pip install "ray[default]")'


@dataclass(frozen=True)
class Task:
    """One unit of work: ``function(*args)``, reported as ``name``."""

    name: str
    function: Callable[..., Any]
    args: tuple = ()


@dataclass
class Outcome:
    """What became of a task: its ``result``, or the ``error`` (one line) of its last attempt."""

    task: Task
    result: Any = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def check_engine(engine: str, num_gpus: float = 0.0) -> None:
    """One-line errors for an unknown engine, a GPU request the local pool cannot honour, or a missing Ray."""
    if engine not in ENGINES:
        raise ValueError(f"--engine {engine!r}: allowed values are {', '.join(ENGINES)}")
    if not num_gpus >= 0:
        raise ValueError(f"--num-gpus {num_gpus!r}: a number >= 0 (GPUs per task)")
    if engine == "local" and num_gpus > 0:
        raise ValueError("--num-gpus: only the ray engine places tasks on GPUs; add --engine ray")
    if engine == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError(f"--engine ray: {RAY_INSTALL_HINT}") from None


def add_engine_arguments(parser) -> None:
    """``--engine``, ``--address``, ``--num-gpus`` and ``--num-threads``, as every script with a batch of tasks
    takes them."""
    parser.add_argument("--engine", default="local", choices=ENGINES,
                        help="local: a process pool of --workers (default); ray: one Ray task per unit of work")
    parser.add_argument("--address", default=None,
                        help="engine ray: the cluster to join (default $RAY_ADDRESS; neither: a local Ray instance "
                             "with --workers CPUs)")
    parser.add_argument("--num-gpus", type=float, default=0.0, help="engine ray: GPUs per task (default 0)")
    parser.add_argument("--num-threads", type=int, default=1,
                        help="torch threads per task (1 is the fastest for these small networks; parallelism "
                             "comes from --workers)")


def check_engine_arguments(parser, args) -> None:
    """``parser.error`` (one line, exit 2) for engine flags that cannot work, before any work starts."""
    # imported here: the validation module imports SB3 (and torch), which a parser printing its help does not need
    from sb3_murppo.common.learning.validation import thread_count_error

    if problem := thread_count_error(args.num_threads):
        parser.error(problem)
    if args.address is not None and args.engine != "ray":
        parser.error("--address: only the ray engine joins a cluster; add --engine ray")
    try:
        check_engine(args.engine, args.num_gpus)
    except ValueError as error:
        parser.error(str(error))


def _worker_count(workers: int | None) -> int:
    """``workers``, or this machine's CPU count where it is not given."""
    return workers or os.cpu_count() or 1


class EngineError(RuntimeError):
    """The engine could not start (a Ray cluster that cannot be joined): one line, before any task ran."""


def run_tasks(tasks: Sequence[Task], engine: str = "local", workers: int | None = None, address: str | None = None,
              num_gpus: float = 0.0, retries: int = 1, progress: bool = True, desc: str = "tasks"
              ) -> Iterator[Outcome]:
    """Run every task on ``engine``; yield an :class:`Outcome` per task as it finishes (in no set order).
    ``progress`` shows a progress bar when stderr is a terminal (a log file gets no bar lines). Consume it
    in ``contextlib.closing(...)``: an interrupted consumer then stops the workers at once."""
    check_engine(engine, num_gpus)
    if not tasks:  # nothing to run (every run already finished): start no pool and no Ray instance
        return
    workers = _worker_count(workers)
    outcomes = (_run_local(tasks, workers, retries) if engine == "local"
                else _run_ray(tasks, workers, address, num_gpus, retries))
    if progress and sys.stderr.isatty():
        from tqdm.auto import tqdm

        outcomes = tqdm(outcomes, total=len(tasks), desc=desc, unit="task")
    yield from outcomes


def _describe(error: BaseException) -> str:
    """The last line of an error's traceback: its type and message."""
    return traceback.format_exception_only(type(error), error)[-1].strip()


def _run_local(tasks: Sequence[Task], workers: int, retries: int) -> Iterator[Outcome]:
    attempts = [0] * len(tasks)
    pending = list(range(len(tasks)))
    while pending:
        again = []
        # A worker that dies (killed, out of memory) breaks the whole pool: every task it had in flight
        # fails with BrokenProcessPool and is resubmitted, within its retries, on a fresh pool.
        with ProcessPoolExecutor(max_workers=min(workers, len(pending))) as pool:
            futures = {pool.submit(tasks[i].function, *tasks[i].args): i for i in pending}
            try:
                for future in as_completed(futures):
                    i = futures[future]
                    try:
                        result = future.result()
                    except Exception as error:  # BrokenProcessPool too
                        attempts[i] += 1
                        if attempts[i] <= retries:
                            again.append(i)
                        else:
                            yield Outcome(tasks[i], error=_describe(error))
                        continue
                    yield Outcome(tasks[i], result)
            except BaseException:  # Ctrl-C, SIGTERM (as KeyboardInterrupt) or a consumer that stopped early
                _stop_pool(pool)
                raise
        pending = again


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop at once: queued tasks cancelled, running workers terminated (the pool would otherwise finish
    every queued task before an interrupted command could exit)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown forgets them
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.kill()  # SIGKILL: the workers inherit the command's SIGTERM handler, which they would catch


def _start_ray(workers: int, address: str | None) -> bool:
    """Join the cluster at ``address`` (or ``RAY_ADDRESS``), or start a local instance with ``workers`` CPUs,
    unless Ray is running in this process already; whether it was started here (and so is to be shut down)."""
    import ray

    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS")
    if address:
        try:
            ray.init(address=address, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as error:  # no cluster there, or not Ray's
            raise EngineError(f"--address {address}: could not join a Ray cluster there "
                              f"({message_line(error)}); start one with `ray start --head`, or "
                              "leave --address and RAY_ADDRESS out for a local Ray instance") from None
    else:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    return True


@contextlib.contextmanager
def engine_session(engine: str, workers: int | None = None, address: str | None = None) -> Iterator[None]:
    """One engine for several batches of tasks (``compare``'s training runs, then its final evaluation): with
    ``engine="ray"`` the cluster is joined, or a local instance started, once for the block, and every
    :func:`run_tasks` call inside uses it (a local start and shutdown cost about 7 s on the 2-core machine, and
    its workers' imports are paid once); an instance started here is shut down at the end. The local pool needs
    nothing. Raises :class:`EngineError` where the cluster cannot be joined, before any task runs."""
    if engine != "ray":
        yield
        return
    import ray

    started = _start_ray(_worker_count(workers), address)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _run_ray(tasks: Sequence[Task], workers: int, address: str | None, num_gpus: float,
             retries: int) -> Iterator[Outcome]:
    import ray

    started = _start_ray(workers, address)
    _ship_by_value({task.function for task in tasks})
    try:
        # max_retries: a lost task (its worker or node died); retry_exceptions: a task that raised.
        remotes = {function: ray.remote(num_cpus=1, num_gpus=num_gpus, max_retries=retries, retry_exceptions=True)(
            function) for function in {task.function for task in tasks}}
        refs = {remotes[task.function].options(name=task.name).remote(*task.args): task for task in tasks}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                task = refs.pop(ref)
                try:
                    yield Outcome(task, ray.get(ref))
                except ray.exceptions.RayTaskError as error:
                    yield Outcome(task, error=_describe(error.as_instanceof_cause()))
                except ray.exceptions.RayError as error:  # lost worker or node, after its retries
                    yield Outcome(task, error=_describe(error).splitlines()[0])
    finally:
        if started:
            ray.shutdown()


def _ship_by_value(functions: set[Callable[..., Any]]) -> None:
    """Functions from scripts (``benchmarks/*.py``, not installed) travel to Ray workers by value.

    Ray pickles a function by reference to its module, which a worker on another node (or one started
    outside this source tree) cannot import unless that module is installed; ``sb3_murppo`` and ``envs``
    are (every node needs ``pip install sb3-murppo``), the scripts are not.
    """
    import sys

    from ray import cloudpickle

    for function in functions:
        module = sys.modules.get(function.__module__)
        if module is not None and function.__module__ != "__main__" and not function.__module__.startswith(
                ("sb3_murppo", "envs")):
            cloudpickle.register_pickle_by_value(module)


__all__ = ["ENGINES", "RAY_INSTALL_HINT", "Outcome", "Task", "add_engine_arguments", "check_engine",
           "check_engine_arguments", "run_tasks"]
