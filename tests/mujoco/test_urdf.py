"""The MuJoCo loader finds collision meshes with the library's one resolver, confined to the
robot's folders as the viewer's are: ``..``, absolute paths and ``file://`` URLs outside them
are refused before anything is read."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

import nftsmc_pin as nf
from nftsmc_pin.exceptions import UnsafeMeshPathError, UnsupportedModelError


def tetrahedron_stl() -> bytes:
    """A tetrahedron of 2 cm as a binary STL file (what MuJoCo reads)."""
    a, b, c, d = (0, 0, 0), (0.02, 0, 0), (0, 0.02, 0), (0, 0, 0.02)
    faces = [(a, c, b), (a, b, d), (a, d, c), (b, c, d)]
    data = bytearray(b"tetrahedron".ljust(80, b" ")) + struct.pack("<I", len(faces))
    for face in faces:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v) for v in face)
        data += struct.pack("<H", 0)
    return bytes(data)


STL = tetrahedron_stl()


def robot_with_mesh(folder: Path, filename: str) -> Path:
    """The paper's arm with a collision mesh on its first link, named ``filename``."""
    text = nf.paper_urdf().read_text()
    collision = (f'<collision><geometry><mesh filename="{filename}"/></geometry></collision>')
    start = text.index("<link", text.index("<link") + 1)  # the first moving link
    end = text.index(">", start) + 1
    path = folder / "robot" / "arm.urdf"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text[:end] + collision + text[end:])
    return path


@pytest.fixture
def outside(tmp_path) -> Path:
    mesh = tmp_path / "secret.stl"  # beside the robot's folder, not in it
    mesh.write_bytes(STL)
    return mesh


@pytest.mark.parametrize("spelling", ["../secret.stl", "../../{tmp}/secret.stl", "{abs}",
                                      "file://{abs}"])
def test_a_collision_mesh_outside_the_robots_folder_is_refused(tmp_path, outside, spelling):
    filename = spelling.format(tmp=tmp_path.name, abs=outside)
    urdf = robot_with_mesh(tmp_path, filename)
    with pytest.raises(UnsafeMeshPathError, match="outside"):
        nf.MujocoPlant(urdf, contacts=True)
    nf.MujocoPlant(urdf, contacts=False)  # without contacts the collision geometry is dropped


def test_a_collision_mesh_inside_the_robots_folder_is_read(tmp_path):
    urdf = robot_with_mesh(tmp_path, "meshes/tet.stl")
    (urdf.parent / "meshes").mkdir()
    (urdf.parent / "meshes" / "tet.stl").write_bytes(STL)
    plant = nf.MujocoPlant(urdf, contacts=True)
    assert plant.mj_model.nmesh == 1


def test_a_missing_or_unreadable_mesh_says_how_to_drop_it(tmp_path):
    urdf = robot_with_mesh(tmp_path, "meshes/none.stl")
    with pytest.raises(UnsupportedModelError, match=r"not found.*contacts=False"):
        nf.MujocoPlant(urdf, contacts=True)
    dae = robot_with_mesh(tmp_path, "arm.dae")
    (dae.parent / "arm.dae").write_text("<COLLADA/>")
    with pytest.raises(UnsupportedModelError, match=r"not supported by MuJoCo.*contacts=False"):
        nf.MujocoPlant(dae, contacts=True)
