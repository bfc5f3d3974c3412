"""``dac serve`` in a subprocess for the web tests (tests/test_web.py, tests/test_web_browser.py): its output
lines arrive in a queue, read by a thread; :meth:`WebServer.stop` is Ctrl-C, then a stack dump and a kill."""

from __future__ import annotations

import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# sets SIGINT to "ignored" and execs dac serve, which inherits it (what a non-interactive shell does to `cmd &`);
# a launcher, not Popen's preexec_fn, which is unsafe in a process with threads (the test worker has some)
_IGNORING_SIGINT = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                    "os.execv(sys.executable, [sys.executable, '-m', 'dac_models', 'serve', *sys.argv[1:]])")


def server_env(tmp: Path) -> dict:
    """The environment of a test's ``dac serve``: offline, unbuffered output, its files under ``tmp``."""
    return {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONUNBUFFERED": "1", "TMPDIR": str(tmp)}


class WebServer:
    """``python -m dac_models serve ARGS`` with ``TMPDIR=tmp``, offline; ``sigint_ignored``: started the way
    ``dac serve &`` in a script starts it, with SIGINT ignored."""

    def __init__(self, args: list, tmp: Path, sigint_ignored: bool = False) -> None:
        env = server_env(tmp)
        cmd = ["-c", _IGNORING_SIGINT] if sigint_ignored else ["-m", "dac_models", "serve"]
        self.proc = subprocess.Popen([sys.executable, *cmd, *args], cwd=str(ROOT), env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.log: list = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.log.append(line)
            self.lines.put(line)

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
                continue
            m = re.search(pattern, line)
            if m:
                return m
        raise AssertionError(f"dac serve did not print {pattern!r}; its output:\n{''.join(self.log)}")

    def stop(self) -> Optional[int]:
        """Ctrl-C, then (if it hangs) kill: the return code of the Ctrl-C, ``None`` when it had to be killed."""
        if self.proc.poll() is not None:
            return self.proc.returncode
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            print("dac serve did not stop within 30 s of Ctrl-C; its stacks follow in its log", file=sys.stderr)
            self.proc.send_signal(signal.SIGUSR1)  # dac serve prints every thread's stack: the log tells where it hung
            time.sleep(2)
            self.proc.kill()
            self.proc.wait(timeout=10)
            return None
        finally:
            if self.proc.poll() is not None:
                self.reader.join(timeout=5)  # the whole log before a test reports it
