"""``vesselvtk serve`` in a child process: a free port, the wait for its URL, the stop.

The tests, the app benchmark and the gallery script drive the server the way a user does,
from the command line, and read the page from the URL it prints.

Examples
--------
>>> from vesselvtk.app.launch import serve_subprocess
>>> with serve_subprocess(["--size", "256"]) as srv:       # doctest: +SKIP
...     print(srv.url)
http://127.0.0.1:40211/
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

__all__ = ["Served", "free_port", "check_port", "serve_subprocess"]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on now.

    Examples
    --------
    >>> from vesselvtk.app.launch import free_port
    >>> 0 < free_port() < 65536
    True
    """
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def check_port(host: str, port: int) -> None:
    """Raise ``OSError`` (as the server's own bind would: address in use, unknown host, no
    permission) unless a server can listen on ``host``:``port`` now. A bind test, so
    ``vesselvtk serve`` says so before it builds its first scene.

    Examples
    --------
    >>> import socket
    >>> from vesselvtk.app.launch import check_port
    >>> with socket.create_server(("127.0.0.1", 0)) as busy:
    ...     try:
    ...         check_port("127.0.0.1", busy.getsockname()[1])
    ...     except OSError as err:
    ...         print(err.strerror)
    Address already in use
    """
    try:  # SO_REUSEADDR as aiohttp's listener: a port in TIME_WAIT is free for it too
        with socket.create_server((host, int(port)), reuse_port=False):
            pass
    except OSError as err:  # without Python's "(while attempting to bind on ...)"
        why = str(err.strerror or err).split(" (while attempting")[0]
        raise OSError(err.errno, why) from None


@dataclass
class Served:
    """A running ``vesselvtk serve``: its ``url``, ``port``, process and output lines (read
    on in the background, so the pipe never fills); ``started_s``: seconds to the URL."""

    url: str
    port: int
    proc: subprocess.Popen
    log: list = field(default_factory=list)
    started_s: float = 0.0


@contextlib.contextmanager
def serve_subprocess(args=(), *, file=None, host="127.0.0.1", port=None, timeout=180.0):
    """Start ``vesselvtk serve [FILE] --host HOST --port PORT ARGS`` with this Python, wait
    until it prints its URL, yield a :class:`Served`, and stop it on exit.

    Raises ``RuntimeError`` with the end of the server's output when it exits or prints no
    URL within ``timeout`` seconds.

    Examples
    --------
    >>> from vesselvtk.app.launch import serve_subprocess
    >>> with serve_subprocess(["--size", "256", "--resolution", "64"]) as srv:  # doctest: +SKIP
    ...     srv.proc.poll() is None
    True
    """
    port = free_port(host) if port is None else int(port)
    argv = ["serve"] + ([str(file)] if file else []) + ["--host", host, "--port", str(port)]
    argv += [str(a) for a in args]
    code = f"import sys; from vesselvtk.cli.main import main; sys.exit(main({argv!r}))"
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    srv = Served(url=f"http://{host}:{port}/", port=port, proc=proc)
    t0 = time.monotonic()
    try:
        assert proc.stdout is not None
        while time.monotonic() - t0 < timeout:
            line = proc.stdout.readline()
            if not line:
                break
            srv.log.append(line)
            if srv.url in line:
                break
        if proc.poll() is not None or not any(srv.url in ln for ln in srv.log):
            raise RuntimeError("vesselvtk serve did not start:\n" + "".join(srv.log[-30:]))
        srv.started_s = time.monotonic() - t0
        out = proc.stdout
        threading.Thread(target=lambda: srv.log.extend(out), daemon=True).start()
        yield srv
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=15)
