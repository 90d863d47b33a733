"""The logs of one run, kept chunk by chunk, so that memory does not grow with the simulated time.

The engine logs into buffers of one chunk (sim.engine.State); each full buffer is handed to a LogStore
(State.keep_logs). A store keeps its first chunks in memory, up to SPILL_BYTES, and from then on appends
every chunk to three anonymous files on disk, in the folder it was given (`airground run`: the fresh folder
beside the results folder that sim.io.ResultsWriter makes; a bare simulate(): the system's temporary
folder, TMPDIR). The files have no name (they are unlinked when made), so nothing is ever left behind,
even by a run that is killed: the system frees their space when the last map of them goes.

arrays() gives the logs as arrays of the same shapes, dtypes and values whatever the path: joined in
memory for a small run, read-only arrays over memory maps of the files for a long one (plain ndarrays,
not numpy.memmap, whose subclass costs much on every small index), which the system pages in and out.
Readers that go through a long run in chunks call release(array, ...) after each chunk, so that the pages
they read leave the process (its resident memory) and stay only in the system's page cache.
"""

import mmap
import tempfile

import numpy as np

SPILL_BYTES = 16 * 2**20  # bytes of logs kept in memory; past that, every chunk goes to disk


class LogStore:
    """The UGV logs (T, N, 6) float64, the phases (T, N) int8 and the UAV logs (M, K) float64 of one run,
    appended chunk by chunk."""

    def __init__(self, n_ugv: int, uav_columns: int, folder=None, spill_bytes: int | None = None):
        self.n_ugv = n_ugv
        self.uav_columns = uav_columns
        self.folder = None if folder is None else str(folder)
        self.spill_bytes = SPILL_BYTES if spill_bytes is None else spill_bytes
        self.clear()

    def clear(self) -> None:
        """Forget every row (a run started again)."""
        if getattr(self, "files", None) is not None:
            for f in self.files:
                f.close()
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.files = None
        self.rows = [0, 0]  # UGV and UAV rows
        self.nbytes = 0

    @property
    def on_disk(self) -> bool:
        return self.files is not None

    def append(self, ugv: np.ndarray, phase: np.ndarray, uav: np.ndarray) -> None:
        """Keep these rows (copied): ugv (r, N, 6), phase (r, N), uav (q, K)."""
        self.rows[0] += len(ugv)
        self.rows[1] += len(uav)
        self.nbytes += ugv.nbytes + phase.nbytes + uav.nbytes
        if self.files is not None:
            self._write(ugv, phase, uav)
            return
        self.parts.append((ugv.copy(), phase.copy(), uav.copy()))
        if self.nbytes > self.spill_bytes:
            self.files = tuple(tempfile.TemporaryFile(dir=self.folder) for _ in range(3))
            for part in self.parts:
                self._write(*part)
            self.parts = []

    def _write(self, *arrays) -> None:
        for f, a in zip(self.files, arrays):
            f.write(np.ascontiguousarray(a).data)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ugv (T, N, 6), phase (T, N), uav (M, K)): every row kept so far."""
        n, k = self.n_ugv, self.uav_columns
        if self.files is None:
            if not self.parts:
                return np.zeros((0, n, 6)), np.zeros((0, n), dtype=np.int8), np.zeros((0, k))
            return tuple(np.concatenate([p[j] for p in self.parts]) for j in range(3))
        t, m = self.rows
        shapes = ((t, n, 6), (t, n), (m, k))
        out = []
        for f, dtype, shape in zip(self.files, (np.float64, np.int8, np.float64), shapes):
            f.flush()
            if 0 in shape:
                out.append(np.zeros(shape, dtype=dtype))
            else:  # a plain array over the map (numpy.memmap's subclass costs much on every small index)
                mm = mmap.mmap(f.fileno(), int(np.prod(shape)) * np.dtype(dtype).itemsize, access=mmap.ACCESS_READ)
                out.append(np.frombuffer(mm, dtype=dtype).reshape(shape))
        return tuple(out)

    def __deepcopy__(self, memo):
        """A store of its own with the same rows (env.core.Lookahead copies a whole engine state)."""
        new = LogStore(self.n_ugv, self.uav_columns, self.folder, self.spill_bytes)
        if self.rows != [0, 0]:
            new.append(*self.arrays())
        return new

    def __iter__(self):
        """The rows as (ugv, phase, uav) parts, in order."""
        if self.files is None:
            return iter(self.parts)
        return iter([self.arrays()])


def release(*arrays) -> None:
    """Drop the pages of these arrays' memory maps from this process (its resident memory); they are read
    again, from the page cache or the disk, when next used. Arrays that are not memory maps are left alone."""
    seen = set()
    for a in arrays:
        mm = a
        while isinstance(mm, (np.ndarray, memoryview)):
            mm = mm.base if isinstance(mm, np.ndarray) else mm.obj
        if not isinstance(mm, mmap.mmap) or id(mm) in seen:
            continue
        seen.add(id(mm))
        try:
            mm.madvise(mmap.MADV_DONTNEED)
        except (AttributeError, OSError, ValueError):  # no madvise here, or a map already closed
            pass
