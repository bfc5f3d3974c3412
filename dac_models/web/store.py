"""Where the web demo keeps files: one private folder per server, swept hourly, removed at exit.

Layout of :attr:`TempStore.root` (``$TMPDIR/dac-web-XXXXXX``)::

    uploads/    what browsers upload (Gradio's upload and output cache: ``GRADIO_TEMP_DIR``)
    results/    one folder per prediction: the downloads, the point cloud, the previews
    scratch/    private copies of camera files while they are read

Every entry of those folders older than ``max_age_s`` (one hour by default) is removed by a sweep that
runs every ``sweep_every_s``; :meth:`TempStore.close` removes the whole root.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Iterator, Optional

__all__ = ["TempStore"]


def _newest_mtime(path: Path) -> float:
    """The newest modification time of ``path`` and (for a folder) of everything inside it."""
    newest = path.lstat().st_mtime
    if path.is_dir() and not path.is_symlink():
        for dirpath, dirnames, filenames in os.walk(path):
            for n in (*dirnames, *filenames):
                try:
                    newest = max(newest, os.lstat(os.path.join(dirpath, n)).st_mtime)
                except OSError:
                    pass
    return newest


class TempStore:
    """The demo server's own temporary folder (see the module notes).

    Args:
        root: the folder to use (created; default: a fresh ``dac-web-*`` folder in the system's
            temporary folder).  :meth:`close` removes it.
        max_age_s: age in seconds after which an upload or a result is removed (default 3600).
        sweep_every_s: seconds between sweeps of the background thread (:meth:`start`).
    """

    def __init__(self, root: Optional[Any] = None, max_age_s: float = 3600.0, sweep_every_s: float = 300.0) -> None:
        if not (max_age_s > 0 and sweep_every_s > 0):
            raise ValueError(f"max_age_s and sweep_every_s must be positive, got {max_age_s!r}, {sweep_every_s!r}")
        self.root = Path(tempfile.mkdtemp(prefix="dac-web-")) if root is None else Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.uploads, self.results, self.scratch = (self.root / n for n in ("uploads", "results", "scratch"))
        for d in (self.uploads, self.results, self.scratch):
            d.mkdir(exist_ok=True)
        self.max_age_s, self.sweep_every_s = float(max_age_s), float(sweep_every_s)
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.closed = False

    def new_result_dir(self) -> Path:
        """A fresh folder for one prediction's files."""
        return Path(tempfile.mkdtemp(prefix="r-", dir=self.results))

    def owns_upload(self, path: Any) -> bool:
        """Whether ``path`` (a path a browser sent) is a file inside :attr:`uploads` (links resolved)."""
        try:
            p = Path(path).resolve(strict=True)
        except (OSError, RuntimeError, TypeError, ValueError):
            return False
        up = self.uploads.resolve()
        return p.is_file() and up in p.parents

    def _entries(self) -> Iterator[Path]:
        for d in (self.uploads, self.results, self.scratch):
            if d.is_dir():
                yield from d.iterdir()

    def sweep(self, now: Optional[float] = None) -> int:
        """Remove every upload and result older than ``max_age_s``; returns how many entries went."""
        now = time.time() if now is None else now
        removed = 0
        for entry in list(self._entries()):
            try:
                if now - _newest_mtime(entry) <= self.max_age_s:
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry, ignore_errors=True)
                else:
                    entry.unlink(missing_ok=True)
                removed += 1
            except OSError:
                continue  # removed meanwhile, or not ours to remove: the next sweep tries again
        return removed

    def start(self) -> None:
        """Sweep every ``sweep_every_s`` seconds in a daemon thread until :meth:`close`."""
        if self._thread is not None:
            return

        def loop() -> None:
            while not self._stop.wait(self.sweep_every_s):
                self.sweep()

        self._thread = threading.Thread(target=loop, name="dac-web-sweep", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the sweeps and remove the whole folder (uploads and results)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None
        shutil.rmtree(self.root, ignore_errors=True)
        self.closed = True

    def __enter__(self) -> TempStore:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
