"""How much of a benchmark's time the host gave to other work: CPU steal, from Linux's ``/proc/stat``.

On a virtual machine the hypervisor can run other guests on this machine's cores; the time a core was
ready to run but held back is counted as *steal*. A timing taken while steal is high is slower, and
unevenly so from one part of a run to the next, so a ratio of two timings from such a spell says little.
The benchmarks print the share of steal over their run beside their figures (:func:`steal_line`), so that
a reader can tell a quiet run from a crowded one.

``/proc/stat``'s first line sums every core's time in clock ticks: user, nice, system, idle, iowait, irq,
softirq, steal, then guest and guest_nice (already inside user and nice, so left out of the total). Systems
without that file (macOS, Windows) report nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

PROC_STAT = Path("/proc/stat")

STEAL_WORTH_NAMING = 0.05
"""The share of steal from which a run's timings are marked as taken on a crowded host."""


def cpu_ticks(stat_text: str | None = None) -> tuple[int, int] | None:
    """All cores' time and their steal time, in clock ticks since boot, from ``/proc/stat`` (or ``stat_text``,
    its contents); None where the system keeps no such file or the line is not in its format."""
    if stat_text is None:
        try:
            stat_text = PROC_STAT.read_text()
        except OSError:
            return None
    for line in stat_text.splitlines():
        fields = line.split()
        if fields and fields[0] == "cpu":
            try:
                ticks = [int(value) for value in fields[1:9]]
            except ValueError:
                return None
            if len(ticks) < 8:  # kernels before 2.6.11 have no steal column
                return None
            return sum(ticks), ticks[7]
    return None


class StealMeter:
    """The share of the machine's time that was steal between :meth:`start` (at construction) and each
    :meth:`share`."""

    def __init__(self, stat_text: str | None = None):
        self.started = cpu_ticks(stat_text)

    def share(self, stat_text: str | None = None) -> float | None:
        """Steal over all cores' time since the meter started, in [0, 1]; None where it cannot be read or no tick
        passed."""
        now = cpu_ticks(stat_text)
        if self.started is None or now is None or now[0] <= self.started[0]:
            return None
        return (now[1] - self.started[1]) / (now[0] - self.started[0])


def steal_percent(share: float | None) -> str:
    """A share of steal as the benchmarks print it (``3.1 %``), or ``n/a`` where it could not be read."""
    return "n/a" if share is None else f"{100 * share:.1f} %"


def steal_line(meter: StealMeter) -> str:
    """One line for a benchmark's output: the run's share of steal, and what it means for the figures."""
    share = meter.share()
    if share is None:
        return "CPU steal during this run: not reported on this system (no /proc/stat)"
    line = f"CPU steal during this run: {steal_percent(share)} of the machine's time"
    if share >= STEAL_WORTH_NAMING:
        line += (" (the host ran other work on these cores: the timings are slowed, unevenly; "
                 "compare ratios only with runs of little steal)")
    return line


def run_reporting_steal(main: Callable[[], int | None]) -> int | None:
    """``main()``, then its run's :func:`steal_line`; returns what ``main`` returned (a benchmark's exit status).
    A command line that ``main`` refuses or answers with ``--help`` exits before the line."""
    meter = StealMeter()
    status = main()
    print(steal_line(meter), flush=True)
    return status
