"""Make a results folder light enough to commit: per-episode curves summarised, run records dropped.

    python -m sb3_murppo.experiments.slim_results docs/results [FOLDER ...]

For every ``sb3-murppo compare`` output folder under the given folders:

* ``curves.csv`` (one row per training episode of every run) becomes ``curves.csv.gz``: the rewards
  rounded to 0.01 (the figures draw moving averages over 20 episodes), the rates exact (multiples of
  1/T), gzip without a time stamp, so a rerun writes the same bytes. ``sb3-murppo plot`` reads
  either form.
* ``kl.csv`` (per update and UAV) becomes ``kl.csv.gz``, the KL divergences to 4 significant digits.
* an evaluation's ``scores.json`` (every episode's metrics, marl-eval's layout) becomes ``scores.json.gz``,
  unchanged inside (``gzip -dk`` gives the file marl-eval reads).
* ``runs/*.json`` (a finished run's settings and curves, kept so that ``compare.py`` can re-score
  without retraining) are removed: the curves are already in ``curves.csv.gz``, and ``compare.py``
  with the same ``--out`` retrains the missing runs.

The tables (``results.md``, ``final_eval.csv``, ``summary.md``, ``aggregates.json``), the figures and the
models are kept.
"""

from __future__ import annotations

import csv
import gzip
import io
import sys
from pathlib import Path

from sb3_murppo.scripts.help import command_parser

REWARD_COLUMNS = ("team_reward", "reward_uav_")


def _gzip(path: Path, data: bytes) -> Path:
    """``data`` to ``path.gz`` (no time stamp: the same bytes on every run), ``path`` removed."""
    target = path.with_name(path.name + ".gz")
    target.write_bytes(gzip.compress(data, compresslevel=9, mtime=0))
    path.unlink()
    return target


def slim_csv(path: Path, columns: tuple[str, ...], number_format: str) -> Path:
    """``path`` → ``path.gz`` with the values of the columns starting with ``columns`` reformatted."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]) if rows else [], lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (format(float(v), number_format) if k.startswith(columns) and v not in ("", None)
                             else v) for k, v in row.items()})
    return _gzip(path, text.getvalue().encode())


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("folders", nargs="+", metavar="FOLDER", help="folders holding compare.py outputs")
    args = parser.parse_args(argv)
    for folder in map(Path, args.folders):
        if not folder.is_dir():
            parser.error(f"{folder}: no such folder")
        for curves in sorted(folder.rglob("curves.csv")):
            print(f"{curves} -> {slim_csv(curves, REWARD_COLUMNS, '.2f')}")
        for kl in sorted(folder.rglob("kl.csv")):
            print(f"{kl} -> {slim_csv(kl, ('approx_kl',), '.4g')}")
        for scores in sorted(folder.rglob("scores.json")):
            print(f"{scores} -> {_gzip(scores, scores.read_bytes())}")
        for record in sorted(folder.rglob("runs/*.json")):
            record.unlink()
        for runs in sorted(folder.rglob("runs")):
            if runs.is_dir() and not any(runs.iterdir()):
                runs.rmdir()
    return 0


if __name__ == "__main__":
    sys.exit(main())
