"""The viewer reads nothing outside the robot's packages, whatever the spelling of the path.

Each escape is refused with :class:`UnsafeMeshPathError` naming the path (or left out with
a warning under ``unsafe_meshes="skip"``), and an inotify watch on the file outside proves
that no process (Python, Pinocchio's C++, coal's assimp) ever opened it.
"""

from __future__ import annotations

import base64
import ctypes
import os
import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import (
    InvalidInputError,
    ModelWarning,
    NftsmcError,
    UnsafeMeshPathError,
    URDFModelError,
)
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.viz import viewer

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the no-read proof uses Linux's inotify")

_IN_ACCESS, _IN_OPEN, _IN_NONBLOCK = 0x1, 0x20, 0o4000


class OpenWatch:
    """Counts the opens and reads of some files by any process (Linux inotify)."""

    def __init__(self, *paths):
        self.libc = ctypes.CDLL(None, use_errno=True)
        self.fd = self.libc.inotify_init1(_IN_NONBLOCK)
        assert self.fd >= 0
        for path in paths:
            assert self.libc.inotify_add_watch(self.fd, os.fsencode(path),
                                               _IN_OPEN | _IN_ACCESS) >= 0

    def events(self) -> int:
        count = 0
        while True:
            try:
                data = os.read(self.fd, 65536)
            except BlockingIOError:
                return count
            offset = 0
            while offset < len(data):
                _, _, _, length = struct.unpack_from("iIII", data, offset)
                offset += 16 + length
                count += 1

    def close(self):
        os.close(self.fd)


def stl(marker: str) -> str:
    return (f"solid {marker}\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n"
            "  vertex 0.1 0 0\n  vertex 0 0.1 0\n endloop\nendfacet\n"
            f"endsolid {marker}\n")


def urdf_with_meshes(*filenames: str) -> str:
    visuals = "".join(f'<visual><geometry><mesh filename="{name}"/></geometry></visual>'
                      for name in filenames)
    return ('<?xml version="1.0"?><robot name="r"><link name="a"/>'
            '<link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" '
            f'iyy="1" iyz="0" izz="1"/></inertial>{visuals}</link>'
            '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>'
            '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
            '</robot>')


@pytest.fixture
def tree(tmp_path):
    """tmp/outside/secret.* (must never be read) and a package tmp/ws/pkg with a URDF."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.stl").write_text(stl("SECRET-SENTINEL"))
    (outside / "secret.png").write_bytes(b"\x89PNG SECRET-SENTINEL")
    (outside / "secret.mtl").write_text("newmtl SECRET-SENTINEL\n")
    package = tmp_path / "ws" / "pkg"
    (package / "urdf").mkdir(parents=True)
    meshes = package / "meshes"
    meshes.mkdir()
    (meshes / "ok.stl").write_text(stl("SAFE-MARKER"))
    (meshes / "link_out.stl").symlink_to(outside / "secret.stl")
    (package / "escape").symlink_to(outside, target_is_directory=True)
    (meshes / "tex.dae").write_text(collada("../../../outside/secret.png"))
    (meshes / "abs.dae").write_text(collada(str(outside / "secret.png")))
    (meshes / "mat.obj").write_text("mtllib ../../../outside/secret.mtl\nv 0 0 0\nv 1 0 0\n"
                                    "v 0 1 0\nf 1 2 3\n")
    (meshes / "obj_abs.obj").write_text(f"mtllib {outside / 'secret.mtl'}\nv 0 0 0\n")
    os.mkfifo(meshes / "fifo.stl")
    (tmp_path / "ws" / "other").mkdir()
    (tmp_path / "ws" / "other" / "secret.stl").symlink_to(outside / "secret.stl")
    return tmp_path


def collada(image: str) -> str:
    return ('<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/'
            'COLLADASchema" version="1.4.1"><library_images><image id="t"><init_from>'
            f'{image}</init_from></image></library_images></COLLADA>')


def secrets(root: Path) -> list[Path]:
    return [root / "outside" / name for name in ("secret.stl", "secret.png", "secret.mtl")]


def escapes(root: Path) -> list[tuple[str, str, str]]:
    """(case, mesh filename, pattern of the message) for each spelling of an escape."""
    secret = root / "outside" / "secret.stl"
    return [
        ("package dot-dot", "package://pkg/../../outside/secret.stl",
         r"resolves to .*outside/secret.stl, outside its package folder"),
        ("package dot-dot deep", "package://pkg/meshes/../../../outside/secret.stl",
         r"outside its package folder"),
        ("package name dot-dot", "package://../outside/secret.stl",
         r"package:// needs a package name"),
        ("empty package name", "package:///../outside/secret.stl",
         r"package:// needs a package name"),
        ("ancestor package dot-dot", "package://pkg/urdf/../../../outside/secret.stl",
         r"outside its package folder"),
        ("absolute path", str(secret), r"outside the URDF's folder and the package_dirs"),
        ("file URL", secret.as_uri(), r"outside the URDF's folder"),
        ("file URL on localhost", f"file://localhost{secret}", r"outside the URDF's folder"),
        ("file URL on a host", f"file://evil{secret}", r"file:// URL must name a local"),
        ("device", "/dev/zero", r"resolves to /dev/zero, outside the URDF's folder"),
        ("relative dot-dot", "../../../outside/secret.stl",
         r"resolves to .*outside/secret.stl, outside the URDF's folder \(a relative"),
        ("symbolic link to a file", "package://pkg/meshes/link_out.stl",
         r"link_out.stl.* resolves to .*outside/secret.stl"),
        ("symbolic link to a folder", "package://pkg/escape/secret.stl",
         r"outside its package folder"),
        ("percent-encoded dots", "package://pkg/%2e%2e/%2e%2e/outside/secret.stl",
         r"percent-encoded character"),
        ("percent-encoded slash", "package://pkg/..%2f..%2foutside/secret.stl",
         r"percent-encoded character"),
        ("backslashes", "package://pkg\\..\\..\\outside\\secret.stl", r"a backslash"),
        ("mixed slashes", "package://pkg/..\\../outside/secret.stl", r"a backslash"),
        ("http URL", "http://example.com/secret.stl", r"not http: URLs"),
        ("COLLADA texture dot-dot", "package://pkg/meshes/tex.dae",
         r"tex.dae' names the file '../../../outside/secret.png'.*outside its folder"),
        ("COLLADA texture absolute", "package://pkg/meshes/abs.dae",
         r"abs.dae' names the file .*secret.png'.*outside its folder"),
        ("OBJ material library dot-dot", "package://pkg/meshes/mat.obj",
         r"mat.obj' names the file '../../../outside/secret.mtl'"),
        ("OBJ material library absolute", "package://pkg/meshes/obj_abs.obj",
         r"obj_abs.obj' names the file .*secret.mtl'"),
    ]


def case_ids(cases):
    return [c[0] for c in cases]


ESCAPE_IDS = case_ids(escapes(Path("/x")))


@pytest.mark.parametrize("index", range(len(ESCAPE_IDS)), ids=ESCAPE_IDS)
def test_every_escape_is_refused_and_nothing_outside_is_read(tree, index):
    _, filename, pattern = escapes(tree)[index]
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes(filename))
    watch = OpenWatch(*secrets(tree))
    try:
        with pytest.raises(UnsafeMeshPathError, match=pattern) as caught:
            viewer.load_visual(urdf)
        message = str(caught.value)
        assert filename in message or repr(filename) in message  # it names the culprit
        assert "link 'b', visual" in message and "unsafe_meshes='skip'" in message
        assert isinstance(caught.value, URDFModelError) and isinstance(caught.value, NftsmcError)
        with pytest.warns(ModelWarning, match="left out"):
            _, _, visual = viewer.load_visual(urdf, unsafe_meshes="skip")
        assert visual.ngeoms == 0
        assert watch.events() == 0, "a file outside the package was opened"
    finally:
        watch.close()


def test_the_watch_sees_reads_even_by_pinocchio(tree):
    """The proof can fail: a mesh Pinocchio (C++) loads shows up in the watch."""
    ok = tree / "ws" / "pkg" / "meshes" / "ok.stl"
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/ok.stl"))
    watch = OpenWatch(ok)
    try:
        _, _, visual = viewer.load_visual(urdf)
        assert visual.ngeoms == 1
        assert Path(visual.geometryObjects[0].meshPath) == ok.resolve()
        assert watch.events() > 0
    finally:
        watch.close()


def test_a_sibling_folder_is_not_a_package_of_the_robot(tree):
    """The URDF's ancestors are its own packages, not every folder beside them."""
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://other/secret.stl"))
    watch = OpenWatch(*secrets(tree))
    try:
        with pytest.raises(URDFModelError, match=r"no package folder 'other' found"):
            viewer.load_visual(urdf)
        assert watch.events() == 0
    finally:
        watch.close()


def test_folders_further_up_are_packages_only_with_a_package_xml(tree):
    """package://ws/... names the URDF's grandparent only if it holds a package.xml."""
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://ws/pkg/meshes/ok.stl"))
    with pytest.raises(URDFModelError, match=r"no package folder 'ws' found"):
        viewer.load_visual(urdf)
    (tree / "ws" / "package.xml").write_text("<package/>")
    assert viewer.load_visual(urdf)[2].ngeoms == 1
    urdf.write_text(urdf_with_meshes("package://ws/../outside/secret.stl"))
    with pytest.raises(UnsafeMeshPathError, match="outside its package folder"):
        viewer.load_visual(urdf)
    # an absolute path after package:/// is a package name, as Pinocchio reads it
    urdf.write_text(urdf_with_meshes(f"package:///{tree / 'outside' / 'secret.stl'}"))
    watch = OpenWatch(*secrets(tree))
    try:
        with pytest.raises(URDFModelError, match=r"no package folder '[^']+' found"):
            viewer.load_visual(urdf)
        assert watch.events() == 0
    finally:
        watch.close()


def test_not_a_regular_file_is_refused_without_blocking(tree):
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/fifo.stl"))
    with pytest.raises(URDFModelError, match=r"fifo.stl' is not a regular file"):
        viewer.load_visual(urdf, unsafe_meshes="skip")  # missing files are errors either way


def test_unchecked_format_and_missing_mesh(tree):
    (tree / "ws" / "pkg" / "meshes" / "m.gltf").write_text("{}")
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/m.gltf"))
    with pytest.raises(URDFModelError, match=r"format '.gltf' is not supported"):
        viewer.load_visual(urdf)
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/none.stl"))
    with pytest.raises(URDFModelError, match=r"no package folder 'pkg' found|not found"):
        viewer.load_visual(urdf)


def test_relative_and_explicit_paths_inside_are_read(tree):
    package = tree / "ws" / "pkg"
    (package / "urdf" / "local.stl").write_text(stl("LOCAL"))
    urdf = package / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("local.stl", str(package / "urdf" / "local.stl")))
    assert viewer.load_visual(urdf)[2].ngeoms == 2
    # an absolute path inside a package folder given by the caller
    urdf.write_text(urdf_with_meshes(str(package / "meshes" / "ok.stl"),
                                     "package://pkg/meshes/ok.stl"))
    with pytest.raises(UnsafeMeshPathError, match="outside the URDF's folder"):
        viewer.load_visual(urdf)
    assert viewer.load_visual(urdf, package_dirs=[tree / "ws"])[2].ngeoms == 2
    # the caller's package folders do not open the way out either
    urdf.write_text(urdf_with_meshes("package://pkg/../../outside/secret.stl"))
    with pytest.raises(UnsafeMeshPathError):
        viewer.load_visual(urdf, package_dirs=[tree / "ws"])


def test_bad_unsafe_meshes_choice(tree):
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/ok.stl"))
    with pytest.raises(InvalidInputError, match=r"unsafe_meshes must be one of \('error', "
                                                r"'skip'\); got 'ignore'"):
        viewer.load_visual(urdf, unsafe_meshes="ignore")


def test_material_textures_are_dropped_unread(tree):
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    text = urdf_with_meshes("package://pkg/meshes/ok.stl").replace(
        "</geometry></visual>", f'</geometry><material name="m"><texture filename="'
        f'{tree / "outside" / "secret.png"}"/></material></visual>')
    urdf.write_text(text)
    watch = OpenWatch(*secrets(tree))
    try:
        assert viewer.load_visual(urdf)[2].ngeoms == 1
        assert watch.events() == 0
    finally:
        watch.close()


def test_example_robots_load_their_meshes():
    for name, lock in (("ur5", ()), ("panda", ("panda_finger_joint1", "panda_finger_joint2"))):
        _, collision, visual = viewer.load_visual(nf.example_robot_urdf(name), lock_joints=lock)
        assert visual.ngeoms > 0 and collision.ngeoms > 0
        assert all(Path(g.meshPath).is_absolute() for g in visual.geometryObjects
                   if g.meshPath)


def page_bytes(page: str) -> bytes:
    """Every base64 payload of an exported page, decoded and joined."""
    chunks = re.findall(r"base64,([A-Za-z0-9+/=]+)", page)
    return b"".join(base64.b64decode(chunk) for chunk in chunks) + page.encode()


def test_export_html_skip_mode_embeds_nothing_from_outside(tree, tmp_path):
    """One page with every spelling at once: the safe mesh is in it, the secrets are not."""
    pytest.importorskip("meshcat")
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    names = [filename for _, filename, _ in escapes(tree)]
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/ok.stl", *names))
    model = nf.load_model(urdf)
    result = simulate(model, None, None, np.zeros(1), np.zeros(1), 0.1, 1e-2)
    with pytest.raises(UnsafeMeshPathError):
        viewer.export_html(result, tmp_path / "refused.html", urdf)
    assert not (tmp_path / "refused.html").exists()
    watch = OpenWatch(*secrets(tree))
    try:
        with pytest.warns(ModelWarning) as warned:
            out = viewer.export_html(result, tmp_path / "page.html", urdf, path_frame=None,
                                     unsafe_meshes="skip")
        assert len([w for w in warned if issubclass(w.category, ModelWarning)]) == len(names)
        assert watch.events() == 0
    finally:
        watch.close()
    content = page_bytes(out.read_text())
    assert b"SAFE-MARKER" in content  # the search does find embedded mesh bytes
    assert b"SECRET-SENTINEL" not in content


def test_ros_package_path_is_a_package_folder(tree, tmp_path_factory, monkeypatch):
    elsewhere = tmp_path_factory.mktemp("elsewhere") / "r.urdf"
    elsewhere.write_text(urdf_with_meshes("package://pkg/meshes/ok.stl"))
    with pytest.raises(URDFModelError, match="no package folder 'pkg' found"):
        viewer.load_visual(elsewhere)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tree / "ws"))
    assert viewer.load_visual(elsewhere)[2].ngeoms == 1
    elsewhere.write_text(urdf_with_meshes("package://pkg/../../outside/secret.stl"))
    with pytest.raises(UnsafeMeshPathError, match="outside its package folder"):
        viewer.load_visual(elsewhere)


def test_references_inside_the_package_are_accepted(tree):
    from nftsmc_pin.model.mesh_paths import check_references, referenced_files

    meshes = tree / "ws" / "pkg" / "meshes"
    (tree / "ws" / "pkg" / "textures").mkdir()
    (tree / "ws" / "pkg" / "textures" / "t.png").write_bytes(b"png")
    (meshes / "in.dae").write_text(collada("../textures/t.png"))
    (meshes / "in.obj").write_text("mtllib in.mtl\nv 0 0 0\n")
    assert referenced_files(meshes / "in.dae") == ["../textures/t.png"]
    assert referenced_files(meshes / "in.obj") == ["in.mtl"]
    root = (tree / "ws" / "pkg").resolve()
    check_references("in.dae", (meshes / "in.dae").resolve(), root)
    check_references("in.obj", (meshes / "in.obj").resolve(), root)
    with pytest.raises(UnsafeMeshPathError, match="outside its folder"):
        check_references("in.dae", (meshes / "in.dae").resolve(), meshes.resolve())


def test_collada_with_a_dtd_is_refused(tree):
    meshes = tree / "ws" / "pkg" / "meshes"
    (meshes / "dtd.dae").write_text('<?xml version="1.0"?><!DOCTYPE c [<!ENTITY x SYSTEM '
                                    f'"{(tree / "outside" / "secret.png").as_uri()}">]>'
                                    '<COLLADA>&x;</COLLADA>')
    urdf = tree / "ws" / "pkg" / "urdf" / "r.urdf"
    urdf.write_text(urdf_with_meshes("package://pkg/meshes/dtd.dae"))
    watch = OpenWatch(*secrets(tree))
    try:
        with pytest.raises(URDFModelError, match="document type declaration"):
            viewer.load_visual(urdf)
        assert watch.events() == 0
    finally:
        watch.close()
