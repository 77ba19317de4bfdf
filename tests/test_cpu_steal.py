"""The benchmarks' CPU steal meter (sb3_murppo.scripts.cpu_steal) on /proc/stat texts."""

import pytest

from sb3_murppo.scripts import cpu_steal
from sb3_murppo.scripts.cpu_steal import StealMeter, cpu_ticks, run_reporting_steal, steal_line

# user nice system idle iowait irq softirq steal guest guest_nice, then one line per core
STAT_BEFORE = "cpu  600 10 100 1200 20 0 10 60 5 0\ncpu0 300 5 50 600 10 0 5 30 5 0\nintr 12345\n"
STAT_AFTER = "cpu  700 10 120 1300 20 0 10 140 5 0\ncpu0 350 5 60 650 10 0 5 70 5 0\nintr 12400\n"


def test_the_machine_line_gives_all_cores_time_and_steal_without_the_guest_columns():
    assert cpu_ticks(STAT_BEFORE) == (2000, 60)
    assert cpu_ticks(STAT_AFTER) == (2300, 140)


@pytest.mark.parametrize("text", ["", "cpu0 1 2 3 4 5 6 7 8\n", "cpu  1 2 3 4 5 6 7\n", "cpu  1 2 x 4 5 6 7 8\n"])
def test_a_text_without_the_machine_line_in_its_format_reports_nothing(text):
    assert cpu_ticks(text) is None


def test_a_system_without_proc_stat_reports_nothing(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu_steal, "PROC_STAT", tmp_path / "no-such-file")
    assert cpu_ticks() is None
    assert steal_line(StealMeter()) == "CPU steal during this run: not reported on this system (no /proc/stat)"


def test_the_share_is_steal_over_all_time_between_the_two_readings():
    meter = StealMeter(STAT_BEFORE)
    assert meter.share(STAT_AFTER) == pytest.approx(80 / 300)
    assert meter.share(STAT_BEFORE) is None  # no tick passed


def _meter_with_share(share: float) -> StealMeter:
    meter = StealMeter("cpu  0 0 0 0 0 0 0 0\n")
    meter.share = lambda: share
    return meter


def test_the_line_names_a_crowded_host_from_five_percent():
    assert steal_line(_meter_with_share(0.012)) == "CPU steal during this run: 1.2 % of the machine's time"
    crowded = steal_line(_meter_with_share(0.267))
    assert crowded.startswith("CPU steal during this run: 26.7 % of the machine's time (the host ran other work")
    assert "compare ratios only with runs of little steal" in crowded


def test_the_line_comes_after_the_benchmarks_output_and_its_status_is_kept(capsys):
    def main() -> int:
        print("figures")
        return 3

    assert run_reporting_steal(main) == 3
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "figures" and lines[1].startswith("CPU steal during this run: ")
