"""The meshcat server: a subprocess that listens where its URL says, and stops when asked.

:class:`MeshcatServer` starts meshcat's server in a Python subprocess: its command socket
(ZeroMQ) listens on 127.0.0.1, its web server (HTTP and WebSocket, what the browser opens)
on 127.0.0.1 too unless another host is asked for. meshcat 0.3.2's own launcher
(``meshcat.Visualizer()`` without ``zmq_url``) binds its web server to every interface,
whatever URL it prints, and leaves its process running until the interpreter exits; the
server here listens where its URL says and stops on :meth:`MeshcatServer.close`, at the
end of a ``with`` block, when the interpreter exits, or soon after its parent process dies.

meshcat is imported only when a server starts; without it, :func:`import_meshcat` raises
:class:`~nftsmc_pin.exceptions.MissingExtraError`, which names the extra to install.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import queue
import subprocess
import sys
import threading
import time

from ..exceptions import InvalidInputError, MissingExtraError, NftsmcError

#: The host the meshcat server listens on by default: this machine only.
DEFAULT_HOST = "127.0.0.1"


def import_meshcat():
    """Import meshcat (and the parts of it used here), or say how to install it."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:
        raise MissingExtraError(
            'the 3-D viewer needs meshcat, which is not installed: pip install "nftsmc-pin[viz]"'
            f" ({exc})",
            name="meshcat",
        ) from exc
    return meshcat


# Runs in the server subprocess: meshcat's ZMQWebSocketBridge, with its ZeroMQ socket on
# the loopback interface and its web server on the requested host only (meshcat 0.3.2
# passes no address to tornado's listen(), which then binds every interface).
_SERVER_CODE = r"""
import functools, os, socket, sys
import tornado.ioloop
from meshcat.servers.zmqserver import ZMQWebSocketBridge

web_host, parent = sys.argv[1], int(sys.argv[2])
try:  # meshcat would try 1000 ports on an address it cannot listen on
    probe = socket.socket(socket.AF_INET6 if ":" in web_host else socket.AF_INET)
    probe.bind((web_host, 0))
    probe.close()
except OSError as exc:
    print("error=" + str(exc), flush=True)
    sys.exit(2)


class Bridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        app.listen = functools.partial(app.listen, address=web_host)
        return app

bridge = Bridge(host="127.0.0.1")
url_host = "[" + web_host + "]" if ":" in web_host else web_host
bridge.web_url = bridge.web_url.replace("//127.0.0.1:", "//" + url_host + ":", 1)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
quiet = os.open(os.devnull, os.O_WRONLY)
os.dup2(quiet, 1)
os.dup2(quiet, 2)


def stop_when_orphaned():
    if os.getppid() != parent:
        tornado.ioloop.IOLoop.current().stop()

tornado.ioloop.PeriodicCallback(stop_when_orphaned, 500).start()
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


class MeshcatServer:
    """A meshcat server in a subprocess, listening on one host; a context manager.

    Args:
        host: the address the browser connects to (the web server's); the default
            ``127.0.0.1`` serves this machine only, ``0.0.0.0`` every interface. The
            command socket (ZeroMQ) always listens on 127.0.0.1.
        timeout: how long to wait for the server to start [s].

    Attributes:
        host: as given.
        zmq_url: the command socket, for ``meshcat.Visualizer(zmq_url=...)``.
        web_url: the page to open in a browser.
        process: the server's :class:`subprocess.Popen`.

    Raises:
        MissingExtraError: meshcat is not installed.
        InvalidInputError: nothing can listen on ``host`` here.
        NftsmcError: the server did not start (its error output is in the message).
    """

    def __init__(self, host: str = DEFAULT_HOST, *, timeout: float = 30.0):
        import_meshcat()
        self.host = host
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE, host, str(os.getpid())],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        atexit.register(self.close)
        try:
            self.zmq_url, self.web_url = self._read_urls(timeout)
        except BaseException:
            self.close()
            raise

    def _read_urls(self, timeout: float) -> tuple[str, str]:
        lines: queue.Queue = queue.Queue()

        def read():  # in a thread: a pipe's readline has no timeout
            for raw in self.process.stdout:
                lines.put(raw.decode("utf-8", errors="replace").strip())
            lines.put(None)

        self._reader = threading.Thread(target=read, daemon=True)
        self._reader.start()
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        while len(urls) < 2:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise NftsmcError(f"the meshcat server did not start within {timeout:g} s"
                                  ) from None
            if line is None:
                self.process.wait()
                output = self.process.stderr.read().decode("utf-8", errors="replace")
                reason = "\n".join(line for line in output.splitlines()
                                   if not line.startswith("Port: "))  # meshcat's port search
                raise NftsmcError(f"the meshcat server (host {self.host!r}) exited with code "
                                  f"{self.process.returncode}: {reason.strip()[-2000:]}")
            key, sep, value = line.partition("=")
            if key == "error":
                raise InvalidInputError(f"the meshcat server cannot listen on host "
                                        f"{self.host!r}: {value}")
            if sep and key in ("zmq_url", "web_url"):
                urls[key] = value
        return urls["zmq_url"], urls["web_url"]

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self.process.poll() is None

    def close(self) -> None:
        """Stop the server process and wait for it (idempotent)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        reader = getattr(self, "_reader", None)
        if reader is not None:
            reader.join(timeout=5)  # it reads the pipe to its end, which has come
        for stream in (self.process.stdout, self.process.stderr):
            if stream is not None:
                stream.close()
        atexit.unregister(self.close)

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"MeshcatServer({self.web_url!r}, pid {self.process.pid}, {state})"


def probe(zmq_url: str, timeout: float = 5.0) -> None:
    """Check that a meshcat server answers at ``zmq_url`` (meshcat itself would wait forever)."""
    import zmq

    context = zmq.Context.instance()
    socket = context.socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    try:
        socket.connect(zmq_url)
        socket.send(b"url")
        if not socket.poll(int(timeout * 1000)):
            raise InvalidInputError(f"no meshcat server answers at {zmq_url!r} within "
                                    f"{timeout:g} s (start one with meshcat-server, or pass "
                                    "zmq_url=None to start one)")
        socket.recv()
    except zmq.ZMQError as exc:
        raise InvalidInputError(f"cannot reach a meshcat server at {zmq_url!r}: {exc}") from exc
    finally:
        socket.close()


def connect(zmq_url: str):
    """A ``meshcat.Visualizer`` on a running server, without meshcat's message on stdout."""
    meshcat = import_meshcat()
    with contextlib.redirect_stdout(io.StringIO()):
        return meshcat.Visualizer(zmq_url=zmq_url)


def disconnect(vis) -> None:
    """Close a ``meshcat.Visualizer``'s command socket (the server keeps running)."""
    with contextlib.suppress(Exception):
        vis.window.zmq_socket.close(linger=0)
