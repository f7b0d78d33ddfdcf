"""A run's decoded samples spooled to disk in blocks: the monitor's series in fixed memory.

The monitor keeps every sample of an hour-long run until the end (metrics.json and
timeseries.npz are computed from the whole series). Held as Python objects that costs hundreds of
bytes per message; here each sample is one row of a preallocated numpy block (stamp + float64
values), written to an unlinked temporary file whenever the block is full and read back whole at
the end, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
import tempfile

import numpy as np

#: Rows per block: what the spool holds in memory between two writes.
BLOCK_ROWS = 2048


@dataclass
class Series:
    """Samples of one topic by stamp: increasing unique stamps (ns) and their values, one row
    each."""

    stamps: np.ndarray
    values: np.ndarray

    @classmethod
    def from_dict(cls, samples: dict, width: int) -> "Series":
        """From ``{stamp: values}``."""
        stamps = np.array(sorted(samples), dtype=np.int64)
        values = np.array([samples[s] for s in stamps.tolist()], dtype=float)
        return cls(stamps, values.reshape(len(stamps), width))

    def __len__(self) -> int:
        return len(self.stamps)

    def at(self, stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The values at ``stamps`` (NaN rows where there is none) and where there is one."""
        i = np.minimum(np.searchsorted(self.stamps, stamps), max(len(self.stamps) - 1, 0))
        found = (self.stamps[i] == stamps) if len(self.stamps) else np.zeros(len(stamps), bool)
        out = np.full((len(stamps), self.values.shape[1]), np.nan)
        out[found] = self.values[i[found]]
        return out, found


class SampleSpool:
    """Samples ``(stamp_ns, float64[width])`` in arrival order, in memory one block at a time.

    :meth:`series` gives them back by stamp, the last sample of a stamp winning (as a dict
    filled in arrival order would). The file is anonymous: it goes when the spool is closed
    or the process ends, however it ends.
    """

    def __init__(self, width: int, block_rows: int = BLOCK_ROWS) -> None:
        self.dtype = np.dtype([("stamp", "<i8"), ("values", "<f8", (width,))])
        self._block = np.zeros(block_rows, self.dtype)
        self._fill = 0
        self._file = None
        self._written = 0

    def __len__(self) -> int:
        return self._written + self._fill

    def append(self, stamp_ns: int, values) -> None:
        """One sample; ``values`` of the spool's width."""
        row = self._block[self._fill]
        row["stamp"] = stamp_ns
        row["values"] = values
        self._fill += 1
        if self._fill == len(self._block):
            self._flush()

    def _flush(self) -> None:
        if self._file is None:
            self._file = tempfile.TemporaryFile(prefix="heli_spool_")
        self._file.write(self._block[:self._fill].tobytes())
        self._written += self._fill
        self._fill = 0

    def rows(self) -> np.ndarray:
        """Every sample so far, in arrival order (a structured array: ``stamp``, ``values``)."""
        parts = []
        if self._file is not None:
            self._file.flush()
            self._file.seek(0)
            parts.append(np.frombuffer(self._file.read(), self.dtype))
            self._file.seek(0, 2)
        parts.append(self._block[:self._fill].copy())
        return np.concatenate(parts)

    def series(self) -> Series:
        """The samples by stamp; of several samples with one stamp, the last."""
        newest_first = self.rows()[::-1]
        stamps, first = np.unique(newest_first["stamp"], return_index=True)
        return Series(stamps, newest_first["values"][first])

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
