"""A campaign's progress bar over runs (tqdm, on stderr), and its lines of news."""

from __future__ import annotations

import sys


class ProgressBar:
    """tqdm progress bar over runs (stderr), or nothing."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit="run", desc="campaign", file=sys.stderr,
                            smoothing=0.0)

    def update(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def write(self, line: str) -> None:
        """A line of news above the bar (stderr), shown whether or not the bar is."""
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
