"""Mesh paths of a URDF, resolved only inside the robot's package folders.

A URDF names its meshes as ``package://NAME/PATH``, as a path relative to the URDF, or
as an absolute path or ``file://`` URL; meshes may name more files (a COLLADA file's
texture images, an OBJ file's material library). The viewer embeds mesh and texture
bytes in its pages, so a hostile URDF could otherwise smuggle any readable file of the
machine into an exported HTML page (``package://pkg/../../../home/me/.ssh/id_rsa``).

:func:`checked_geometry_urdf` resolves every such path, before any of them is opened,
by these rules, and hands Pinocchio a copy of the URDF whose mesh paths are the checked
absolute ones (so Pinocchio, coal and meshcat read exactly what was checked):

* ``package://NAME/PATH`` resolves to ``ROOT/PATH`` with ``ROOT`` the first existing of
  ``DIR/NAME`` for each folder DIR of ``package_dirs`` (then ``ROS_PACKAGE_PATH`` and
  ``AMENT_PREFIX_PATH``'s ``share``), the folder ``NAME`` inside the URDF's folder, the
  URDF's folder or its parent if called ``NAME`` (``NAME/robot.urdf``,
  ``NAME/urdf/robot.urdf``), an ancestor up to four levels up called ``NAME`` that holds a
  ROS ``package.xml``, or example-robot-data's own folder for ``NAME = example-robot-data``
  (never a folder beside these: a URDF does not read its neighbours' files);
* a relative path resolves against the URDF's folder, which is then its ``ROOT``;
* an absolute path or ``file://`` URL must lie inside the URDF's folder or one of the
  ``package_dirs`` given;
* textures and material libraries resolve against their mesh's folder and must lie in
  the mesh's ``ROOT``.

"Inside" is decided on the real path (``os.path.realpath``: symbolic links and ``..``
followed), so a symbolic link pointing out of the package is an escape too. Spellings
that Pinocchio, the operating system and a browser could read differently are refused
outright: backslashes, percent-encoded characters (``%2e%2e``), control characters,
other URL schemes, an empty package name. The file must be a regular file (not a FIFO
or a device) of a mesh format whose references are checked here (STL, COLLADA, OBJ,
PLY). Material ``<texture>`` elements, which no viewer here reads, are dropped.
"""

from __future__ import annotations

import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

from ..exceptions import ModelWarning, NftsmcError, UnsafeMeshPathError, URDFModelError

#: What to do with a mesh whose path is unsafe: refuse the URDF, or leave the mesh out.
UNSAFE_MESH_CHOICES = ("error", "skip")

#: Mesh formats whose references to other files are checked (meshcat shows the first three;
#: Pinocchio turns PLY into triangles).
MESH_SUFFIXES = (".stl", ".dae", ".obj", ".ply")

_PACKAGE = "package://"
_FILE = "file://"
_ENCODED = re.compile(r"%[0-9A-Fa-f]{2}")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_ANCESTOR_DEPTH = 4  # how far up the URDF's folders a package folder NAME is looked for


@dataclass(frozen=True)
class Roots:
    """The folders mesh paths of one URDF may resolve into."""

    urdf_dir: Path  # real path of the URDF's folder
    package_dirs: tuple  # (given path, real path) of the package_dirs given, then ROS's
    given: int  # how many of package_dirs were given by the caller (trusted for abs paths)
    ancestors: tuple  # real paths of the URDF's folder and its ancestors, nearest first
    example_robot_data: Path | None


def _real(path) -> Path:
    return Path(os.path.realpath(path))


def _inside(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def _ros_dirs() -> list[str]:
    dirs = [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    dirs += [str(Path(d) / "share") for d in
             os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    return dirs


def make_roots(urdf_path: Path, package_dirs: Iterable[str | os.PathLike] = ()) -> Roots:
    """The folders meshes of ``urdf_path`` may come from (see the module docstring)."""
    urdf_dir = _real(urdf_path).parent
    given = [Path(d) for d in package_dirs]
    dirs = tuple((d, _real(d)) for d in [*given, *map(Path, _ros_dirs())])
    # The URDF's folder and its parent may be its package (NAME/robot.urdf,
    # NAME/urdf/robot.urdf); a folder further up only if it says so with a package.xml.
    ancestors = tuple(folder for depth, folder in
                      enumerate([urdf_dir, *urdf_dir.parents][:_ANCESTOR_DEPTH])
                      if depth < 2 or (folder / "package.xml").is_file())
    try:
        from .robots import example_robot_data_dir

        erd = _real(example_robot_data_dir().parent)  # .../share/example-robot-data
    except NftsmcError:
        erd = None
    return Roots(urdf_dir, dirs, len(given), ancestors, erd)


def _refuse_spelling(filename: str) -> str | None:
    """Why a path's spelling is refused before it is resolved, or None."""
    if not filename.strip():
        return "an empty path"
    if "\\" in filename:
        return "a backslash (paths use '/'; a backslash is read differently by Windows tools)"
    if _ENCODED.search(filename):
        return ("a percent-encoded character (such as %2e for '.'); Pinocchio does not decode "
                "them but browsers do, so they are refused")
    if any(ord(c) < 32 or ord(c) == 127 for c in filename):
        return "a control character"
    return None


def resolve_mesh(filename: str, roots: Roots, suffixes: tuple[str, ...] = MESH_SUFFIXES,
                 reader: str = "the viewer") -> tuple[Path, Path]:
    """The real path of a mesh named ``filename`` in the URDF, and the root it lies in.

    The one resolver of mesh files: the viewer's (its default ``suffixes``) and the MuJoCo
    loader's (the formats MuJoCo reads) alike.

    Args:
        filename: the mesh's path as the URDF writes it.
        roots: the folders it may resolve into (:func:`make_roots`).
        suffixes: the formats accepted, lower case.
        reader: who reads the mesh, for the message about a format it cannot read.

    Raises:
        UnsafeMeshPathError: a refused spelling, or a path that resolves outside its root.
        URDFModelError: the mesh does not exist, is not a regular file, or has a format
            the reader does not read (or whose references are not checked).
    """
    problem = _refuse_spelling(filename)
    if problem is not None:
        raise UnsafeMeshPathError(f"mesh path {filename!r} is refused: it contains {problem}")
    if filename.startswith(_PACKAGE):
        path, root = _resolve_package(filename, roots)
    elif filename.startswith(_FILE):
        rest = filename[len(_FILE):]
        host, slash, tail = rest.partition("/")
        if host not in ("", "localhost") or not slash:
            raise UnsafeMeshPathError(f"mesh path {filename!r} is refused: a file:// URL must "
                                      "name a local absolute path (file:///...)")
        path, root = _resolve_absolute(filename, Path("/" + tail), roots)
    elif _SCHEME.match(filename):
        raise UnsafeMeshPathError(f"mesh path {filename!r} is refused: only package://, "
                                  "file:// and plain paths are read, not "
                                  f"{filename.split(':', 1)[0]}: URLs")
    elif filename.startswith("/"):
        path, root = _resolve_absolute(filename, Path(filename), roots)
    else:
        root = roots.urdf_dir
        path = _contained(filename, root / filename, root, "the URDF's folder (a relative "
                          "path stays in it; name other meshes package://NAME/PATH)")
    _check_file(filename, path, suffixes, reader)
    return path, root


def _resolve_package(filename: str, roots: Roots) -> tuple[Path, Path]:
    # package:///NAME/PATH (a slash too many) is read by Pinocchio as package://NAME/PATH
    name, _, relative = filename[len(_PACKAGE):].lstrip("/").partition("/")
    if name in ("", ".", "..") or not relative:
        raise UnsafeMeshPathError(f"mesh path {filename!r} is refused: package:// needs a "
                                  "package name and a path inside it (package://NAME/PATH)")
    label = "its package folder"
    candidates = [(real / name, label) for _, real in roots.package_dirs]
    candidates.append((roots.urdf_dir / name, label))
    candidates += [(folder, label) for folder in roots.ancestors if folder.name == name]
    if roots.example_robot_data is not None and name == roots.example_robot_data.name:
        candidates.append((roots.example_robot_data, label))
    for folder, label in candidates:  # the first folder that has PATH (as Pinocchio does)
        if folder.is_dir() and os.path.lexists(folder / relative):
            root = _real(folder)
            return _contained(filename, folder / relative, root, label), root
    searched = ", ".join(str(folder) for folder, _ in candidates)
    raise URDFModelError(f"mesh {filename!r}: no package folder {name!r} found (searched: "
                         f"{searched}); pass its parent folder in package_dirs")


def _resolve_absolute(filename: str, path: Path, roots: Roots) -> tuple[Path, Path]:
    real = _real(path)
    trusted = [roots.urdf_dir] + [real_dir for _, real_dir in
                                  roots.package_dirs[:roots.given]]
    for root in trusted:
        if _inside(real, root):
            return real, root
    where = ", ".join(str(r) for r in trusted)
    raise UnsafeMeshPathError(f"mesh path {filename!r} is refused: it resolves to {real}, "
                              f"outside the URDF's folder and the package_dirs given ({where})")


def _contained(filename: str, path: Path, root: Path, label: str) -> Path:
    real = _real(path)
    if not _inside(real, root):
        raise UnsafeMeshPathError(f"mesh path {filename!r} is refused: it resolves to {real}, "
                                  f"outside {label} ({root})")
    return real


def _check_file(filename: str, path: Path, suffixes: tuple[str, ...], reader: str) -> None:
    if not path.exists():
        raise URDFModelError(f"mesh {filename!r} not found ({path})")
    if not path.is_file():
        raise URDFModelError(f"mesh {filename!r} is not a regular file ({path})")
    if path.suffix.lower() not in suffixes:
        raise URDFModelError(f"mesh {filename!r}: format {path.suffix or '(none)'!r} is not "
                             f"supported by {reader} (supported: {', '.join(suffixes)})")


def referenced_files(mesh: Path) -> list[str]:
    """The files a mesh names: a COLLADA file's images, an OBJ file's material libraries.

    Raises:
        URDFModelError: a COLLADA file that is not well-formed XML or declares a DTD.
    """
    suffix = mesh.suffix.lower()
    if suffix == ".obj":
        names = []
        with mesh.open("rb") as stream:
            for raw in stream:
                line = raw.decode("utf-8", errors="replace").strip()
                if line.startswith("mtllib"):
                    names.append(line[len("mtllib"):].strip())
        return [n for n in names if n]
    if suffix == ".dae":
        return _collada_images(mesh)
    return []


def _collada_images(mesh: Path) -> list[str]:
    images: list[str] = []
    depth = {"library_images": 0, "init_from": 0}
    text: list[str] = []

    def local(tag: str) -> str:
        return tag.rsplit("}", 1)[-1].rsplit(" ", 1)[-1]

    def start(name, _attributes):
        tag = local(name)
        if tag in depth:
            depth[tag] += 1
            if tag == "init_from":
                text.clear()

    def end(name):
        tag = local(name)
        if tag in depth:
            if tag == "init_from" and depth["library_images"] > 0:
                images.append("".join(text).strip())
            depth[tag] -= 1

    def data(chunk):
        if depth["init_from"]:
            text.append(chunk)

    def refuse(*_args):
        raise URDFModelError(f"mesh {mesh}: a COLLADA file with a document type declaration "
                             "or entities is refused")

    parser = expat.ParserCreate(namespace_separator=" ")
    parser.StartElementHandler, parser.EndElementHandler = start, end
    parser.CharacterDataHandler = data
    parser.StartDoctypeDeclHandler = parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    try:
        with mesh.open("rb") as stream:
            parser.ParseFile(stream)
    except expat.ExpatError as exc:
        raise URDFModelError(f"mesh {mesh}: not a well-formed COLLADA file ({exc})") from exc
    return [image for image in images if image]


def check_references(filename: str, mesh: Path, root: Path) -> None:
    """Refuse a mesh that names a file outside ``root`` (texture, material library).

    Raises:
        UnsafeMeshPathError: naming the mesh and the reference.
    """
    for reference in referenced_files(mesh):
        problem = _refuse_spelling(reference)
        if problem is None and reference.startswith(_FILE):
            problem = "a file:// URL"
        if problem is not None:
            raise UnsafeMeshPathError(f"mesh {filename!r} names the file {reference!r}, which "
                                      f"is refused: it contains {problem}")
        real = _real(mesh.parent / reference)  # an absolute reference replaces the folder
        if not _inside(real, root):
            raise UnsafeMeshPathError(f"mesh {filename!r} names the file {reference!r}, which "
                                      f"resolves to {real}, outside its folder {root}")


def checked_geometry_urdf(xml_text: str, urdf_path: Path,
                          package_dirs: Iterable[str | os.PathLike] = (),
                          unsafe_meshes: str = "error") -> str:
    """A copy of the URDF whose every mesh path is a checked real path (see the module).

    Args:
        xml_text: the URDF (already checked: well-formed, no DTD).
        urdf_path: where it was read from (relative paths resolve against its folder).
        package_dirs: folders to resolve ``package://`` paths in (``DIR/NAME/PATH``).
        unsafe_meshes: ``"error"`` refuses the URDF at the first unsafe mesh path;
            ``"skip"`` leaves that ``<visual>`` or ``<collision>`` out, with a
            :class:`~nftsmc_pin.exceptions.ModelWarning` naming it.

    Returns:
        The URDF text to build the geometry from.

    Raises:
        UnsafeMeshPathError: a mesh path (or a file a mesh names) outside its root, or a
            refused spelling, with ``unsafe_meshes="error"``.
        URDFModelError: a mesh that does not exist or cannot be read (in either mode).
        InvalidInputError: an ``unsafe_meshes`` that is neither choice.
    """
    from ..exceptions import InvalidInputError

    if unsafe_meshes not in UNSAFE_MESH_CHOICES:
        raise InvalidInputError(f"unsafe_meshes must be one of {UNSAFE_MESH_CHOICES}; got "
                                f"{unsafe_meshes!r}")
    from .loader import check_xml

    check_xml(xml_text, urdf_path)  # a caller's own text: no DTD, no entity
    roots = make_roots(urdf_path, package_dirs)
    root_element = ET.fromstring(xml_text)
    for link in root_element.iter("link"):
        for kind in ("visual", "collision"):
            for element in list(link.findall(kind)):
                for mesh in element.iter("mesh"):
                    filename = mesh.get("filename", "")
                    try:
                        path, root = resolve_mesh(filename, roots)
                        check_references(filename, path, root)
                    except UnsafeMeshPathError as exc:
                        message = f"{urdf_path}: link {link.get('name')!r}, {kind}: {exc}"
                        if unsafe_meshes == "error":
                            raise UnsafeMeshPathError(
                                f"{message} (unsafe_meshes='skip' leaves such meshes out)"
                            ) from None
                        warnings.warn(f"{message}; left out (unsafe_meshes='skip')",
                                      ModelWarning, stacklevel=4)
                        link.remove(element)
                        break
                    except URDFModelError as exc:
                        raise URDFModelError(f"{urdf_path}: link {link.get('name')!r}, {kind}: "
                                             f"{exc}") from None
                    mesh.set("filename", str(path))
    for material in root_element.iter("material"):
        for texture in list(material.findall("texture")):
            material.remove(texture)
    return ET.tostring(root_element, encoding="unicode")
