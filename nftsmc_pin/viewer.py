"""3-D views of robots and runs in meshcat (the optional extra ``viz``).

Four entry points, all on Pinocchio's :class:`pinocchio.visualize.MeshcatVisualizer`:

* :func:`load_visual`: the model and its collision and visual geometry from a URDF,
  with example-robot-data's ``package://`` meshes resolved;
* :func:`show`: a live scene in the browser (a local meshcat server);
* :func:`replay`: a :class:`~nftsmc_pin.simulate.Result` played live, the reference
  configuration as a translucent ghost and the end-effector path as a line;
* :func:`export_html`: the same animation in one self-contained HTML file that opens
  offline in any browser.

The meshcat server (a Python subprocess) is started by :class:`MeshcatServer`: its
command socket (ZeroMQ) listens on 127.0.0.1, its web server (HTTP and WebSocket, what
the browser opens) on 127.0.0.1 too unless another host is asked for. meshcat 0.3.2's
own launcher (``meshcat.Visualizer()`` without ``zmq_url``) binds its web server to every
interface, whatever URL it prints, and leaves its process running until the interpreter
exits; the server here listens where its URL says and stops on
:meth:`MeshcatServer.close`, at the end of a ``with`` block, when the interpreter exits,
or soon after its parent process dies.

meshcat is imported only when one of these functions runs; without it they raise
:class:`MissingExtraError`, which names the extra to install.
"""

from __future__ import annotations

import atexit
import contextlib
import html
import io
import numbers
import os
import queue
import subprocess
import sys
import threading
import time
import webbrowser
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ._validation import as_vector
from .exceptions import InvalidInputError, MissingExtraError, NftsmcError, URDFModelError
from .mesh_paths import checked_geometry_urdf
from .model import lock_configuration, read_unlocked

#: The host the meshcat server listens on by default: this machine only.
DEFAULT_HOST = "127.0.0.1"

#: The frame whose path :func:`replay` and :func:`export_html` draw by default (the
#: paper's arm has it; robots without it get no path).
DEFAULT_PATH_FRAME = "ee_link"

#: RGBA of the reference ghost.
GHOST_RGBA = (0.25, 0.55, 1.0, 0.35)

_ROBOT_NODE = "robot"
_GHOST_NODE = "reference"
_PATHS_NODE = "paths"
_PATH_COLOR = 0xFF7F0E  # the robot's end-effector path: orange
_REFERENCE_PATH_COLOR = 0x3F8FFF  # the reference's: light blue
_VIEW_DIRECTION = np.array([0.45, -1.0, 0.5])  # from the view's centre towards the camera
_CAMERA_DISTANCE = 1.7  # in radii of the sphere the robot stays in


def _import_meshcat():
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


def _pinocchio_meshcat_visualizer():
    from pinocchio.visualize import MeshcatVisualizer

    return MeshcatVisualizer


# --------------------------------------------------------------------------- models


def load_visual(
    urdf_path: str | os.PathLike,
    model: pin.Model | None = None,
    *,
    lock_joints: Iterable[str] | Mapping[str, float | Iterable[float]] = (),
    package_dirs: Iterable[str | os.PathLike] = (),
    unsafe_meshes: str = "error",
) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """Load a URDF's model with its collision and visual geometry.

    The kinematic model comes from :func:`~nftsmc_pin.model.load_model` (same checks and
    error messages), the geometry from ``pinocchio.buildGeomFromUrdf``; locked joints are
    removed from the model and the geometry together
    (``pinocchio.buildReducedModel``'s overload for geometry models). Primitive shapes
    (the paper's arm) need no mesh file. Every mesh path is resolved, before any file is
    read, inside the robot's package folders (``package://NAME/...``: ``package_dirs``,
    the URDF's own package, example-robot-data) or the URDF's folder (relative paths), and
    so are the textures and material libraries the meshes name; a path that escapes them
    (``..``, a symbolic link, an absolute path elsewhere, ``%2e%2e``, a backslash) is
    refused, see :mod:`nftsmc_pin.mesh_paths`.

    Args:
        urdf_path: the URDF file.
        model: the model the geometry is for, e.g. a plant built with
            ``load_model(urdf_path, lock_joints=...)``: it is returned as is, after a check
            that its joints are the URDF's once ``lock_joints`` are locked. None loads it.
        lock_joints: joints to lock, as in :func:`~nftsmc_pin.model.load_model`.
        package_dirs: more folders to resolve ``package://NAME/PATH`` mesh paths in (as
            ``DIR/NAME/PATH``); absolute mesh paths inside them are accepted too.
        unsafe_meshes: ``"error"`` (default) refuses a URDF with a mesh path outside its
            package folders; ``"skip"`` leaves such meshes out of the scene with a
            :class:`~nftsmc_pin.exceptions.ModelWarning` each.

    Returns:
        ``(model, collision_model, visual_model)``.

    Raises:
        URDFNotFoundError, URDFParseError, URDFModelError, UnsupportedModelError: as
            :func:`~nftsmc_pin.model.load_model` (mimic joints are shown, not refused);
            URDFModelError also when a mesh file cannot be found or read.
        UnsafeMeshPathError: a mesh, texture or material path outside the robot's
            package folders (with ``unsafe_meshes="error"``).
        InvalidInputError: an unknown joint to lock, a ``model`` that does not match, or a
            bad ``unsafe_meshes``.
    """
    path = Path(urdf_path)
    full, _, text = read_unlocked(path)  # the text the model was built from, checked
    checked = checked_geometry_urdf(text, path, package_dirs, unsafe_meshes)
    geometry = []
    for kind in (pin.GeometryType.COLLISION, pin.GeometryType.VISUAL):
        try:  # every mesh path in ``checked`` is absolute and checked: no search path
            geometry.append(pin.buildGeomFromUrdfString(full, checked, kind, package_dirs=[]))
        except (ValueError, RuntimeError) as exc:
            raise URDFModelError(f"{path}: cannot load the {str(kind).lower()} geometry: "
                                 f"{exc}") from exc
    collision_model, visual_model = geometry
    reduced = full
    if lock_joints:
        ids, q_lock = lock_configuration(full, lock_joints)
        reduced, (collision_model, visual_model) = pin.buildReducedModel(
            full, [collision_model, visual_model], ids, q_lock)
    if model is None:
        return reduced, collision_model, visual_model
    if (model.nq, model.nv, list(model.names)) != (reduced.nq, reduced.nv, list(reduced.names)):
        raise InvalidInputError(
            f"the model (nq = {model.nq}, joints {list(model.names[1:])}) is not {path.name}'s "
            f"with lock_joints = {list(lock_joints)!r} (nq = {reduced.nq}, joints "
            f"{list(reduced.names[1:])}); pass the lock_joints the model was built with")
    return model, collision_model, visual_model


# --------------------------------------------------------------------------- server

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
        _import_meshcat()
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


def _probe(zmq_url: str, timeout: float = 5.0) -> None:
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


def _connect(zmq_url: str):
    """A ``meshcat.Visualizer`` on a running server, without meshcat's message on stdout."""
    meshcat = _import_meshcat()
    with contextlib.redirect_stdout(io.StringIO()):
        return meshcat.Visualizer(zmq_url=zmq_url)


def _disconnect(vis) -> None:
    with contextlib.suppress(Exception):
        vis.window.zmq_socket.close(linger=0)


# --------------------------------------------------------------------------- scene


def set_camera(vis, position: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
    """Aim meshcat's default camera: from ``position`` at ``center`` (world frame, z up, [m]).

    meshcat 0.3's camera always looks at, and orbits around, its scene's origin, and has
    no command to move that target. To centre the view on ``center``, the world is moved
    instead: the ``/meshcat`` tree (the robot, the ghost and the paths), the grid and the
    axes are all translated by ``-center``, so the picture is the one a camera at
    ``position`` aimed at ``center`` would take.

    Args:
        vis: a ``meshcat.Visualizer``.
        position: where the camera is [m].
        center: the point at the centre of the view [m].
    """
    position = as_vector("camera position", position, 3)
    center = as_vector("camera center", center, 3)
    shift = pin.SE3(np.eye(3), -center).homogeneous
    for node in ("/meshcat", "/Grid", "/Axes"):
        vis[node].set_transform(shift)
    x, y, z = position - center
    # the camera node is y-up: a world vector (x, y, z) is (x, z, -y) in its parent
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


def _view_for(model: pin.Model, configurations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A camera (position, center) that keeps every frame of the model over the run in view.

    The centre is the middle of the frames' bounding box; the camera looks at it from
    :data:`_VIEW_DIRECTION`, at :data:`_CAMERA_DISTANCE` times the radius of the box's
    circumscribed sphere (meshcat's camera sees 75 degrees vertically: a sphere of radius
    r fills the view's height from 1.64 r).
    """
    data = model.createData()
    points = []
    for q in configurations:
        pin.framesForwardKinematics(model, data, q)
        points += [frame.translation.copy() for frame in data.oMf]
    points = np.array(points)
    low, high = points.min(axis=0), points.max(axis=0)
    center = (low + high) / 2
    radius = max(0.5 * float(np.linalg.norm(high - low)), 0.2) + 0.15  # + the links' width
    direction = _VIEW_DIRECTION / np.linalg.norm(_VIEW_DIRECTION)
    return center + _CAMERA_DISTANCE * radius * direction, center


def _ghost_geometry(collision_model: pin.GeometryModel, visual_model: pin.GeometryModel):
    """The geometry the ghost is drawn with, made to take a translucent colour.

    The collision geometry when there is any (it is usually lighter than the visual
    meshes, and a ghost needs no detail), else the visual one. Mesh files are dropped in
    favour of the triangles Pinocchio already loaded: meshcat 0.3.2 draws Collada (.dae)
    files with their own materials and ignores the colour given. Those triangles are
    already scaled, so the mesh scale is reset.
    """
    source = collision_model if collision_model.ngeoms > 0 else visual_model
    ghost = source.copy()
    for geometry in ghost.geometryObjects:
        if geometry.meshPath and isinstance(getattr(geometry, "geometry", None),
                                            _bvh_types()):
            geometry.meshPath = ""
            geometry.meshScale = np.ones(3)
    return ghost


def _bvh_types() -> tuple[type, ...]:
    try:
        import coal
    except ImportError:
        return ()
    return (coal.BVHModelBase,)


def _load_robot(vis, model, collision_model, visual_model):
    robot = _pinocchio_meshcat_visualizer()(model, collision_model, visual_model)
    robot.initViewer(viewer=vis)
    with _quiet_warnings():
        robot.loadViewerModel(rootNodeName=_ROBOT_NODE)
    return robot


def _load_ghost(vis, model, collision_model, visual_model):
    ghost = _pinocchio_meshcat_visualizer()(model, None,
                                            _ghost_geometry(collision_model, visual_model))
    ghost.initViewer(viewer=vis)
    with _quiet_warnings():
        ghost.loadViewerModel(rootNodeName=_GHOST_NODE, visual_color=list(GHOST_RGBA))
    return ghost


@contextlib.contextmanager
def _quiet_warnings():
    """Pinocchio warns about geometry meshcat cannot draw; the rest of the robot still shows."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


def _path_frame_id(model: pin.Model, path_frame: str | None) -> int | None:
    """The frame to draw the path of; None when not asked for or when the default is absent."""
    if path_frame is None:
        return None
    if model.existFrame(path_frame):
        return model.getFrameId(path_frame)
    if path_frame == DEFAULT_PATH_FRAME:
        return None
    names = ", ".join(frame.name for frame in model.frames)
    raise InvalidInputError(f"path_frame {path_frame!r} is not a frame of the model "
                            f"(frames: {names})")


def _frame_path(model: pin.Model, frame_id: int, configurations: np.ndarray) -> np.ndarray:
    data = model.createData()
    points = np.empty((3, len(configurations)), dtype=np.float32)
    for n, q in enumerate(configurations):
        pin.framesForwardKinematics(model, data, q)
        points[:, n] = data.oMf[frame_id].translation
    return points


def _draw_paths(vis, model, frame_id, q_frames, q_ref_frames) -> None:
    """The frame's path as a line (orange), and the reference's (blue) if given."""
    import meshcat.geometry as g

    vis[_PATHS_NODE].delete()
    if frame_id is None or len(q_frames) < 2:
        return
    lines = [("robot", q_frames, _PATH_COLOR)]
    if q_ref_frames is not None:
        lines.append(("reference", q_ref_frames, _REFERENCE_PATH_COLOR))
    for name, configurations, color in lines:
        points = _frame_path(model, frame_id, configurations)
        vis[f"{_PATHS_NODE}/{name}"].set_object(
            g.Line(g.PointsGeometry(points), g.LineBasicMaterial(color=color, linewidth=2)))


def _check_result(result, model: pin.Model) -> None:
    q = np.asarray(result.q)
    if q.ndim != 2 or q.shape[1] != model.nq or len(q) == 0:
        raise InvalidInputError(
            f"the result's q has shape {q.shape}, the model {model.name!r} has nq = {model.nq}: "
            "pass the URDF (and lock_joints) the run was simulated with")
    if np.shape(result.q_ref) != q.shape or np.shape(result.t) != (len(q),):
        raise InvalidInputError(f"the result's t, q and q_ref disagree in shape: "
                                f"{np.shape(result.t)}, {q.shape}, {np.shape(result.q_ref)}")


def _frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples nearest to 0, 1/fps, 2/fps, ... of simulated time."""
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not fps > 0:
        raise InvalidInputError(f"fps must be a positive number of frames per second; "
                                f"got {fps!r}")
    t = np.asarray(t, dtype=np.float64)
    elapsed = t - t[0]
    count = int(np.floor(elapsed[-1] * fps + 1e-9)) + 1
    times = np.arange(count) / fps
    indices = np.rint(np.interp(times, elapsed, np.arange(len(t)))).astype(int)
    return np.unique(np.clip(indices, 0, len(t) - 1))


# --------------------------------------------------------------------------- live viewer


class Viewer:
    """A live meshcat scene of one robot, from :func:`show`; a context manager.

    Attributes:
        meshcat: the ``meshcat.Visualizer``.
        robot: Pinocchio's ``MeshcatVisualizer`` of the robot (node ``robot``).
        ghost: the reference ghost's ``MeshcatVisualizer`` (node ``reference``), once
            :func:`replay` has drawn it, else None.
        server: the :class:`MeshcatServer` this viewer started and stops on
            :meth:`close`; None when it connected to a server given by its ``zmq_url``.
    """

    def __init__(self, vis, robot, collision_model, visual_model, server=None):
        self.meshcat = vis
        self.robot = robot
        self.ghost = None
        self.server = server
        self._geometry = (collision_model, visual_model)

    @property
    def model(self) -> pin.Model:
        """The robot's kinematic model."""
        return self.robot.model

    @property
    def url(self) -> str:
        """The page that shows the scene."""
        return self.meshcat.url()

    def display(self, q) -> None:
        """Show the robot at configuration ``q`` (size nq)."""
        self.robot.display(as_vector("q", q, self.model.nq))

    def show_ghost(self, q) -> None:
        """Show the translucent reference ghost at ``q`` (loaded on first use)."""
        if self.ghost is None:
            self.ghost = _load_ghost(self.meshcat, self.model, *self._geometry)
        self.meshcat[_GHOST_NODE].set_property("visible", True)
        self.ghost.display(as_vector("q", q, self.model.nq))

    def hide_ghost(self) -> None:
        """Hide the reference ghost, if any."""
        if self.ghost is not None:
            self.meshcat[_GHOST_NODE].set_property("visible", False)

    def set_camera(self, position: Sequence[float],
                   center: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Aim the camera from ``position`` at ``center`` [m] (see :func:`set_camera`)."""
        set_camera(self.meshcat, position, center)

    def wait_for_browser(self) -> None:
        """Block until a browser has the scene open.

        meshcat 0.3.2's server stops answering a client after a ``wait`` request until
        the client reconnects (as meshcat does itself after asking for the URL), so the
        command socket is reconnected afterwards.
        """
        self.meshcat.wait()
        _disconnect(self.meshcat)
        self.meshcat.window.connect_zmq()

    def open(self) -> Viewer:
        """Open the scene in the default web browser."""
        webbrowser.open(self.url, new=2)
        return self

    def close(self) -> None:
        """Disconnect, and stop the server if this viewer started it (idempotent)."""
        _disconnect(self.meshcat)
        if self.server is not None:
            self.server.close()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Viewer({self.model.name!r} at {self.url})"


def show(
    urdf_path: str | os.PathLike,
    q=None,
    *,
    zmq_url: str | None = None,
    open_browser: bool = False,
    host: str = DEFAULT_HOST,
    lock_joints: Iterable[str] | Mapping[str, float | Iterable[float]] = (),
    unsafe_meshes: str = "error",
) -> Viewer:
    """Show a URDF's robot at ``q`` in a live meshcat scene.

    Args:
        urdf_path: the robot.
        q: its configuration (size nq); None for the neutral one.
        zmq_url: a running meshcat server's command socket (e.g. ``meshcat-server``'s,
            ``tcp://127.0.0.1:6000``); None starts a :class:`MeshcatServer` on ``host``,
            stopped by :meth:`Viewer.close`.
        open_browser: open the page in the default browser.
        host: where the started server listens; the default serves this machine only.
            Ignored with ``zmq_url``.
        lock_joints: joints to lock, as in :func:`~nftsmc_pin.model.load_model`.
        unsafe_meshes: ``"error"`` or ``"skip"`` meshes outside the robot's package
            folders (see :func:`load_visual`).

    Returns:
        The :class:`Viewer`; close it (or use it in a ``with`` block) to stop the server.

    Raises:
        MissingExtraError: meshcat is not installed.
        InvalidInputError: a bad ``q``, a ``host`` nothing can listen on, or no server at
            ``zmq_url``.
        ModelError: the URDF cannot be loaded (see :func:`load_visual`).
        NftsmcError: the meshcat server did not start.
    """
    _import_meshcat()
    model, collision_model, visual_model = load_visual(urdf_path, lock_joints=lock_joints,
                                                       unsafe_meshes=unsafe_meshes)
    q = pin.neutral(model) if q is None else as_vector("q", q, model.nq)
    server = None
    if zmq_url is None:
        server = MeshcatServer(host)
        zmq_url = server.zmq_url
    else:
        _probe(zmq_url)
    vis = None
    try:
        vis = _connect(zmq_url)
        for node in (_ROBOT_NODE, _GHOST_NODE, _PATHS_NODE):
            vis[node].delete()  # a shared server may hold another robot's scene
        robot = _load_robot(vis, model, collision_model, visual_model)
        viewer = Viewer(vis, robot, collision_model, visual_model, server)
        viewer.set_camera(*_view_for(model, q[None, :]))
        viewer.display(q)
    except BaseException:
        if vis is not None:
            _disconnect(vis)
        if server is not None:
            server.close()
        raise
    if open_browser:
        viewer.open()
    return viewer


def replay(
    result,
    urdf_path: str | os.PathLike | None,
    *,
    speed: float | None = 1.0,
    viewer: Viewer | None = None,
    ghost: bool = True,
    path_frame: str | None = DEFAULT_PATH_FRAME,
    fps: float = 30,
    lock_joints: Iterable[str] | Mapping[str, float | Iterable[float]] = (),
    unsafe_meshes: str = "error",
) -> Viewer:
    """Play a run in a live meshcat scene.

    The run is shown at ``fps`` frames per simulated second, each frame at its time
    divided by ``speed`` after the start (frames that come too late are skipped, so the
    replay keeps time), or as fast as the scene updates with ``speed=None``.

    Args:
        result: a :class:`~nftsmc_pin.simulate.Result`.
        urdf_path: the robot the run was simulated on; may be None when ``viewer`` is given.
        speed: playback speed (1: real time, 0.5: half speed), or None for no waiting.
        viewer: a :class:`Viewer` to play in (from :func:`show`); None opens a new one on
            a local server, which the caller closes.
        ghost: draw the reference configuration as a translucent ghost.
        path_frame: the frame whose path is drawn as a line (with the reference's when
            ``ghost``); the default ``ee_link`` (the paper's arm) is skipped on models
            without it; None draws no path.
        fps: frames per simulated second.
        lock_joints: joints locked in the simulated model (with ``urdf_path``).
        unsafe_meshes: ``"error"`` or ``"skip"`` meshes outside the robot's package
            folders (with ``urdf_path``; see :func:`load_visual`).

    Returns:
        The viewer played in.

    Raises:
        MissingExtraError: meshcat is not installed.
        InvalidInputError: a result that does not fit the model, a bad speed or fps, or an
            unknown ``path_frame``.
    """
    if speed is not None and (isinstance(speed, bool) or not isinstance(speed, numbers.Real)
                              or not speed > 0):
        raise InvalidInputError(f"speed must be a positive number or None; got {speed!r}")
    own = viewer is None
    if own:
        if urdf_path is None:
            raise InvalidInputError("replay needs urdf_path or a viewer")
        viewer = show(urdf_path, lock_joints=lock_joints, unsafe_meshes=unsafe_meshes)
    try:
        model = viewer.model
        _check_result(result, model)
        t, q, q_ref = np.asarray(result.t), np.asarray(result.q), np.asarray(result.q_ref)
        frames = _frame_indices(t, fps)
        if own:  # frame the whole run (a viewer passed in keeps its camera)
            viewer.set_camera(*_view_for(model, np.vstack([q[frames], q_ref[frames]])))
        _draw_paths(viewer.meshcat, model, _path_frame_id(model, path_frame), q[frames],
                    q_ref[frames] if ghost else None)
        if ghost:
            viewer.show_ghost(q_ref[frames[0]])
        else:
            viewer.hide_ghost()
        start = time.perf_counter()
        for n, k in enumerate(frames):
            if speed is not None:
                delay = start + (t[k] - t[0]) / speed - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -1.0 / fps and n < len(frames) - 1:
                    continue  # late: skip to keep time
            viewer.display(q[k])
            if ghost:
                viewer.ghost.display(q_ref[k])
    except BaseException:
        if own:
            viewer.close()
        raise
    return viewer


# --------------------------------------------------------------------------- HTML export

# meshcat 0.3's page creates the viewer on this line, then queues one asynchronous
# ``fetch(...).then(... viewer.handle_command_bytearray ...)`` per scene command.
_VIEWER_LINE = 'var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));'

# Inserted right after it. The commands' fetches resolve in no fixed order and the meshes
# take a while to parse, while meshcat stores the animation at the scene's root, so its
# command usually arrives first: the animation would play, or finish, while the meshes
# load, and the static poses handled after it would overwrite what the animation mixer
# wrote (three.js's mixer skips writing a value equal to its previous one, so a finished
# animation would not repair them). Here the animation is held back until every other
# command is handled, then loaded, and either played or, with an address ending in
# ``#t=SECONDS``, paused at that time. ``document.body.dataset.nftsmcReady`` is set then.
_PAGE_SCRIPT = """
(function () {
    var total = %d, handled = 0, held = null;
    var handle = viewer.handle_command_bytearray.bind(viewer);
    var setAnimation = viewer.set_animation.bind(viewer);
    viewer.set_animation = function (animations, options) { held = [animations, options]; };
    function ready() {
        viewer.set_animation = setAnimation;
        var match = /(?:^#|&)t=([0-9.eE+-]+)/.exec(window.location.hash);
        var time = match ? parseFloat(match[1]) : NaN;
        if (held !== null) {
            setAnimation(held[0], held[1]);
            var animator = viewer.animator;
            if (isFinite(time)) {
                animator.pause();
                animator.seek(time);
                animator.display_progress(Math.min(Math.max(time, 0), animator.duration));
            }
        }
        document.body.dataset.nftsmcReady = "1";
    }
    viewer.handle_command_bytearray = function (bytes) {
        try { handle(bytes); } finally { handled += 1; if (handled === total) ready(); }
    };
})();
"""


def _add_page_script(page: str) -> str:
    """Play the animation once the scene is loaded, or pause it at ``#t=``; see above.

    A page that is not meshcat 0.3's (no such viewer line) is returned unchanged.
    """
    if page.count(_VIEWER_LINE) != 1:
        return page
    commands = page.split(_VIEWER_LINE, 1)[1].count('fetch("data:')
    return page.replace(_VIEWER_LINE, _VIEWER_LINE + _PAGE_SCRIPT % commands, 1)


def export_html(
    result,
    path: str | os.PathLike,
    urdf_path: str | os.PathLike,
    *,
    fps: float = 30,
    ghost: bool = True,
    path_frame: str | None = DEFAULT_PATH_FRAME,
    lock_joints: Iterable[str] | Mapping[str, float | Iterable[float]] = (),
    camera: Sequence[float] | None = None,
    center: Sequence[float] | None = None,
    title: str | None = None,
    unsafe_meshes: str = "error",
) -> Path:
    """Write a run as one self-contained HTML animation that opens offline.

    The run is subsampled to ``fps`` frames per simulated second and stored as a meshcat
    animation (``meshcat.animation.Animation``) that plays once, in real time, as soon as
    the page has loaded the scene, and then rests on the last frame; meshcat's panel
    (*Open Controls*, *Animations*) replays, pauses and scrubs it. Opened as
    ``FILE.html#t=1.5``, the page instead shows the animation paused at 1.5 s of simulated
    time (from the run's start).
    The file embeds the viewer's JavaScript and every mesh: about 1 MB for the paper's
    arm, 10 MB for a UR5. A meshcat server is started on 127.0.0.1 to assemble the file
    and stopped before this function returns.

    Args:
        result: a :class:`~nftsmc_pin.simulate.Result`.
        path: the HTML file to write.
        urdf_path: the robot the run was simulated on.
        fps: frames per simulated second.
        ghost: draw the reference configuration as a translucent ghost.
        path_frame: the frame whose path is drawn (see :func:`replay`).
        lock_joints: joints locked in the simulated model.
        camera: the camera's position [m]; None: from the direction (0.45, -1, 0.5) of
            ``center``, far enough to keep the whole run in view.
        center: the point at the centre of the view [m] (see :func:`set_camera`); None:
            the middle of the run's bounding box.
        title: the page's title; None: the controller and the robot.
        unsafe_meshes: ``"error"`` (default) refuses a robot with a mesh, texture or
            material path outside its package folders, whose bytes would otherwise be
            embedded in the page; ``"skip"`` leaves such meshes out, with a warning each
            (see :func:`load_visual`).

    Returns:
        The path written.

    Raises:
        MissingExtraError: meshcat is not installed.
        InvalidInputError: a result that does not fit the model, a bad fps, or an unknown
            ``path_frame``.
        UnsafeMeshPathError: a mesh path outside the robot's package folders.
        NftsmcError: the meshcat server did not start.
    """
    meshcat = _import_meshcat()
    model, collision_model, visual_model = load_visual(urdf_path, lock_joints=lock_joints,
                                                       unsafe_meshes=unsafe_meshes)
    _check_result(result, model)
    q, q_ref = np.asarray(result.q), np.asarray(result.q_ref)
    frames = _frame_indices(result.t, fps)
    frame_id = _path_frame_id(model, path_frame)
    if camera is None or center is None:
        auto_camera, auto_center = _view_for(model, np.vstack([q[frames], q_ref[frames]]))
        center = auto_center if center is None else center
        camera = auto_camera - auto_center + center if camera is None else camera
    with MeshcatServer(DEFAULT_HOST) as server:
        vis = _connect(server.zmq_url)
        try:
            robot = _load_robot(vis, model, None, visual_model)  # no hidden collision meshes
            reference = _load_ghost(vis, model, collision_model, visual_model) if ghost else None
            _draw_paths(vis, model, frame_id, q[frames], q_ref[frames] if ghost else None)
            set_camera(vis, camera, center)
            shown = [(robot, q)] + ([(reference, q_ref)] if reference is not None else [])
            for visualizer, configurations in shown:  # the pose before the animation starts
                visualizer.display(configurations[frames[0]])
            if len(frames) > 1:
                animation = meshcat.animation.Animation(default_framerate=fps)
                elapsed = np.asarray(result.t, dtype=np.float64) - result.t[0]
                for k in frames:  # keyframes at the samples' own times (in frames of 1/fps)
                    with animation.at_frame(vis, float(elapsed[k] * fps)) as frame:
                        for visualizer, configurations in shown:
                            visualizer.viewer = frame  # display() records into the frame
                            visualizer.display(configurations[k])
                for visualizer, _ in shown:
                    visualizer.viewer = vis
                vis.set_animation(animation, play=True, repetitions=1)
            page = vis.static_html()
        finally:
            _disconnect(vis)
    if title is None:
        title = f"{result.settings.get('controller', 'run')} on {model.name} (nftsmc-pin)"
    page = page.replace("<title>MeshCat</title>", f"<title>{html.escape(title)}</title>", 1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_add_page_script(page), encoding="utf-8")
    return path
