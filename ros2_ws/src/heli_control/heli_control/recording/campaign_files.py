"""What a campaign writes: results.csv (a row per run, as the rows come) and summary.json."""

from __future__ import annotations

from contextlib import ExitStack
import csv
import json
from pathlib import Path
from typing import Any

from heli_control.sim.campaign import COLUMNS


def _csv_value(v) -> Any:
    return "" if v is None else v


class ResultsCsv:
    """results.csv in ``out``, row by row (columns :data:`~heli_control.sim.campaign.COLUMNS`;
    None written empty): the directory made and the file opened with the first row (a campaign
    that never ran writes none), closed with ``stack``."""

    def __init__(self, out: str | Path, stack: ExitStack) -> None:
        self.out, self.stack = Path(out), stack
        self.writer: csv.DictWriter | None = None

    def write(self, row: dict) -> None:
        if self.writer is None:
            self.out.mkdir(parents=True, exist_ok=True)
            fh = self.stack.enter_context(open(self.out / "results.csv", "w", newline=""))
            self.writer = csv.DictWriter(fh, fieldnames=COLUMNS)
            self.writer.writeheader()
        self.writer.writerow({k: _csv_value(row.get(k)) for k in COLUMNS})


def write_summary(out: Path, document: dict[str, Any]) -> None:
    """summary.json in ``out``: ``document``, indented by one."""
    (out / "summary.json").write_text(json.dumps(document, indent=1) + "\n")
