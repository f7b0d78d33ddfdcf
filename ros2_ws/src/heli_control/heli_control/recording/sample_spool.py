"""A run's decoded samples spooled to disk in blocks: the monitor's series in fixed memory.

The monitor keeps every sample of an hour-long run until the end (metrics.json and
timeseries.npz are computed from the whole series). Held as Python objects that costs hundreds of
bytes per message; here each sample is one row of a preallocated numpy block (stamp + float64
values), written to an unlinked temporary file whenever the block is full and read back whole at
the end, bit for bit.
"""

from __future__ import annotations

import tempfile

import numpy as np

#: Rows per block: what the spool holds in memory between two writes.
BLOCK_ROWS = 2048


class SampleSpool:
    """Samples ``(stamp_ns, float64[width])`` in arrival order, in memory one block at a time.

    :meth:`by_stamp` gives them back as ``{stamp: values}``, the last sample of a stamp winning
    (as a dict filled in arrival order). The file is anonymous: it goes when the spool is closed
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

    def by_stamp(self) -> dict[int, np.ndarray]:
        """``{stamp_ns: values}``; of several samples with one stamp, the last."""
        rows = self.rows()
        return dict(zip(rows["stamp"].tolist(), rows["values"]))

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
