"""Running the web demo: :func:`serve` (what ``dac serve`` calls) and :func:`host_warning`.

The server binds ``127.0.0.1`` by default; another host prints :func:`host_warning`'s warning.  It
never reaches the internet on its own: Gradio's analytics and version check are off, there is no share
link, no server-side rendering, the page uses the system's fonts, and the only outgoing request is the
download of released weights that a user picks in the page.  Ctrl-C (or SIGTERM) stops it: the server
closes and its uploads and results are removed.  ``kill -USR1 <pid>`` prints every thread's stack to stderr
(a server that seems stuck tells where), and goes on serving.
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterator, Optional

__all__ = ["LOCAL_HOSTS", "host_warning", "offline_environment", "serve"]

#: Hosts that keep the demo on this machine.
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def host_warning(host: str, port: int = 7860) -> Optional[str]:
    """The warning for binding ``host`` (``None`` for this machine's loopback addresses)."""
    if host in LOCAL_HOSTS:
        return None
    return (f"dac serve: warning: --host {host} makes the demo reachable from other machines: anyone who can reach "
            f"port {port} can upload photos and run the model here (there is no login); the default, 127.0.0.1, "
            "keeps it on this machine")


def offline_environment() -> None:
    """Settings that keep Gradio and the hub client from phoning home (set before Gradio is imported).

    Analytics and telemetry off; loopback addresses bypass any HTTP proxy (Gradio checks its own
    URL at startup, which must not go to a proxy).
    """
    os.environ["GRADIO_ANALYTICS_ENABLED"] = "False"
    os.environ["HF_HUB_DISABLE_TELEMETRY"] = "1"
    os.environ.pop("GRADIO_SHARE", None)
    for key in ("NO_PROXY", "no_proxy"):
        have = [h for h in os.environ.get(key, "").split(",") if h]
        os.environ[key] = ",".join(dict.fromkeys([*have, "127.0.0.1", "localhost", "::1"]))


def _url(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else ("[::1]" if host in ("::", "::1") else host)
    return f"http://{shown}:{port}/"


def serve(weights: str = "default", host: str = "127.0.0.1", port: int = 7860, *, random_init: Optional[str] = None,
          device: Any = None, max_pixels: Optional[int] = None, preload: bool = True,
          stop: Optional[threading.Event] = None, on_ready: Optional[Callable[[str], Any]] = None) -> int:
    """Serve the demo until Ctrl-C (SIGINT / SIGTERM) or ``stop`` is set; returns 0.

    Args:
        weights: the weights the page starts with (see :class:`~dac_models.web.app.DemoApp`).
        host: the address to bind (default: this machine only).
        port: the TCP port.
        random_init: offer an untrained network of this registered name first (tests).
        device: Torch device.
        max_pixels: the largest photo taken (default 50 MP).
        preload: load the first weights before serving (the first Predict is then quick).
        stop: an event that stops the server when set (tests, embedding).
        on_ready: called with the URL once the server answers.

    Raises:
        OSError: the port cannot be bound.
    """
    offline_environment()
    if hasattr(signal, "SIGUSR1") and threading.current_thread() is threading.main_thread():
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    warning = host_warning(host, port)
    if warning:
        print(warning, file=sys.stderr, flush=True)
    from .app import DemoApp
    from .inputs import MAX_PIXELS, WebInputError

    app = DemoApp(weights, random_init=random_init, device=device, max_pixels=max_pixels or MAX_PIXELS)
    demo = None
    with _stop_signals() as stopping:
        try:
            if preload:
                try:
                    warm = app.warm_up()
                    print(f"dac serve: weights {app.first} loaded in {app.load_seconds():.1f} s "
                          f"(ready in {warm:.1f} s)", flush=True)
                except WebInputError as exc:
                    print(f"dac serve: warning: {exc} (the page reports it on Predict)", file=sys.stderr, flush=True)
            from .ui import build_ui, launch_kwargs

            demo = build_ui(app)
            app.store.start()
            demo.launch(**launch_kwargs(app, host, port))
            url = _url(host, int(demo.server_port))
            print(f"dac serve: Depth Any Camera demo running at {url} (Ctrl-C stops it)", flush=True)
            print(f"dac serve: uploads and results in {app.store.root} (removed after an hour, and at exit)",
                  flush=True)
            if on_ready is not None:
                on_ready(url)
            while stop is None or not stop.is_set():
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            stopping()  # the clean-up (its Gradio part bounded) runs to its end
            if demo is not None:
                _close_within(demo, 10.0)
            app.close()
            print("dac serve: stopped; uploads and results removed", flush=True)
    return 0


def _close_within(demo: Any, seconds: float) -> None:
    """``demo.close()``, waited for at most ``seconds``: Gradio's close can block on a connection of the page
    (seen under load after Ctrl-C), and Ctrl-C must stop the server all the same (its threads are daemons)."""
    t = threading.Thread(target=demo.close, name="dac-serve-close", daemon=True)
    t.start()
    t.join(seconds)
    if t.is_alive():
        print(f"dac serve: warning: the web server did not close within {seconds:.0f} s; stopping without it",
              file=sys.stderr, flush=True)


@contextlib.contextmanager
def _stop_signals() -> Iterator[Callable[[], None]]:
    """SIGINT and SIGTERM raise KeyboardInterrupt inside, from before the server loads and prints its address
    until the function yielded is called (the clean-up starts); after that they only print that the server is
    stopping, so a second Ctrl-C cannot leave the uploads behind. The previous handlers are put back at exit.

    SIGINT too, because a process started in the background by a non-interactive shell (``dac serve &`` in a
    script, a CI job run with ``&``) inherits SIGINT *ignored*: Python then installs no KeyboardInterrupt for
    it and ``kill -INT`` did nothing.  Installed before the address is printed, so a ``kill -INT`` sent once
    it is printed always stops the server (installed after, one sent in between was lost).
    """
    previous: dict = {}

    def on_stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    def on_again(signum: int, frame: Any) -> None:
        print("dac serve: stopping already; removing the uploads and results", file=sys.stderr, flush=True)

    def stopping() -> None:
        for sig in previous:
            signal.signal(sig, on_again)

    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, on_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stopping
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
