"""
A URDF's meshes for the pictures: which files they are on this machine, and which MuJoCo reads.

The dynamics need inertias, not meshes, so the reduced URDF that both models come from has
none (:mod:`biped_control.any_robot.description`). The pictures of a run (the video and the
still) draw a link's meshes where they can: :func:`link_meshes` finds, per link, the files
of its ``<visual>`` meshes, else of its ``<collision>`` ones (a visual in a format MuJoCo
cannot read, such as COLLADA ``.dae``, is often beside an STL collision mesh), resolving

- ``package://PKG/path``: under ``share/PKG`` of each prefix of ``AMENT_PREFIX_PATH`` (as
  ament_index finds a package), under each folder of ``ROS_PACKAGE_PATH`` named PKG or
  holding PKG, and under a folder named PKG that holds the URDF file (a package's URDF
  read from its source or install tree, e.g. example-robot-data's);
- ``file://`` URIs and absolute paths as they are, relative paths from the URDF's folder.

:func:`with_meshes` writes the found meshes back into a URDF text as ``file://`` URIs, so a
bag's or a topic's URDF names files that this machine, and RViz, can open.
:func:`read_mesh` reads an STL or OBJ file's triangles for a page. Pure: no rclpy, no MuJoCo.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np

#: The mesh formats MuJoCo reads (by suffix, any case).
READABLE = ('.stl', '.obj', '.msh')


@dataclass(frozen=True)
class LinkMesh:
    """One mesh of a link: its file, its pose in the link frame and its scale."""

    link: str
    file: str                                   # absolute path on this machine
    xyz: tuple[float, float, float]             # m, in the link frame
    rpy: tuple[float, float, float]             # rad, URDF's fixed-axis roll, pitch, yaw
    scale: tuple[float, float, float]


def _package_roots(package: str, base: Path | None) -> list[Path]:
    """Return the folders that may be package `package`'s root, in search order."""
    roots = [Path(prefix) / 'share' / package
             for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if prefix]
    for folder in os.environ.get('ROS_PACKAGE_PATH', '').split(os.pathsep):
        if folder:
            roots += [Path(folder), Path(folder) / package] if Path(folder).name == package \
                else [Path(folder) / package]
    if base is not None:
        roots += [parent for parent in (base, *base.parents) if parent.name == package]
    return roots


def resolve(filename: str, base: Path | None) -> Path | None:
    """Return the file a URDF's mesh `filename` names on this machine, or None."""
    if filename.startswith('package://'):
        package, _, rest = filename[len('package://'):].partition('/')
        found = [root / rest for root in _package_roots(package, base)]
    elif filename.startswith('file://'):
        found = [Path(unquote(urlparse(filename).path))]
    elif Path(filename).is_absolute():
        found = [Path(filename)]
    else:
        found = [base / filename] if base is not None else []
    return next((path.resolve() for path in found if path.is_file()), None)


def _triple(text: str | None, default: float) -> tuple[float, float, float]:
    values = [float(v) for v in (text or '').split()] or [default]
    values = values * 3 if len(values) == 1 else values
    if len(values) != 3:
        raise ValueError(f'expected 3 numbers, got {text!r}')
    return (values[0], values[1], values[2])


def _meshes_of(link: ET.Element, tag: str, base: Path | None
               ) -> tuple[list[LinkMesh], int, int]:
    """Return a link's `tag` meshes that MuJoCo reads, and how many were missing, unreadable."""
    meshes, missing, unreadable = [], 0, 0
    for element in link.findall(tag):
        mesh = element.find('geometry/mesh')
        if mesh is None:
            continue
        path = resolve(mesh.get('filename', ''), base)
        if path is None:
            missing += 1
            continue
        if path.suffix.lower() not in READABLE:
            unreadable += 1
            continue
        origin = element.find('origin')
        try:
            meshes.append(LinkMesh(
                link=link.get('name', ''), file=str(path),
                xyz=_triple(origin.get('xyz') if origin is not None else None, 0.0),
                rpy=_triple(origin.get('rpy') if origin is not None else None, 0.0),
                scale=_triple(mesh.get('scale'), 1.0)))
        except ValueError:
            missing += 1
    return meshes, missing, unreadable


def link_meshes(robot: ET.Element, base: Path | None) -> tuple[tuple[LinkMesh, ...], list[str]]:
    """
    Return the meshes the pictures can draw of the URDF `robot`, and one note on them.

    Per link its visual meshes; where none of them can be drawn (not found, or a format
    MuJoCo does not read), its collision meshes. `base` is the URDF file's folder (None: a
    text from a topic or a parameter, whose relative paths cannot be resolved).
    """
    found: list[LinkMesh] = []
    missing = unreadable = instead = without = 0
    for link in robot.findall('link'):
        meshes, lost, foreign = _meshes_of(link, 'visual', base)
        missing, unreadable = missing + lost, unreadable + foreign
        if not meshes and (lost or foreign):
            meshes, _, _ = _meshes_of(link, 'collision', base)
            instead += bool(meshes)
            without += not meshes
        found += meshes
    if not (missing or unreadable):
        return tuple(found), []
    return tuple(found), [
        f'meshes: {missing} visual(s) not found on this machine, {unreadable} in a format '
        f'MuJoCo does not read (it reads {", ".join(READABLE)}): {instead} link(s) drawn '
        f'with their collision meshes instead, {without} without meshes']


def with_meshes(urdf: str, meshes: tuple[LinkMesh, ...]) -> str:
    """Return the URDF text `urdf` with `meshes` as its links' visuals, by ``file://`` URI."""
    if not meshes:
        return urdf
    robot = ET.fromstring(urdf)
    links = {link.get('name'): link for link in robot.findall('link')}
    for mesh in meshes:
        visual = ET.SubElement(links[mesh.link], 'visual')
        ET.SubElement(visual, 'origin', xyz=' '.join(map(repr, mesh.xyz)),
                      rpy=' '.join(map(repr, mesh.rpy)))
        geometry = ET.SubElement(visual, 'geometry')
        ET.SubElement(geometry, 'mesh', filename=Path(mesh.file).as_uri(),
                      scale=' '.join(map(repr, mesh.scale)))
    ET.indent(robot)
    return ET.tostring(robot, encoding='unicode')


def _stl_triangles(data: bytes) -> np.ndarray:
    """Return the triangles (F, 3, 3) of an STL file's bytes, binary or ASCII."""
    if len(data) >= 84:
        count = int(np.frombuffer(data, dtype='<u4', count=1, offset=80)[0])
        if len(data) == 84 + 50 * count:
            rows = np.frombuffer(data, dtype=np.dtype([('normal', '<3f4'), ('v', '<3f4', (3,)),
                                                       ('attr', '<u2')]), count=count, offset=84)
            return rows['v'].astype(float)
    words = data.decode('ascii', errors='replace').split()
    points = [[float(w) for w in words[i + 1:i + 4]]
              for i, word in enumerate(words) if word == 'vertex']
    if not points or len(points) % 3:
        raise ValueError('not an STL file')
    return np.array(points).reshape(-1, 3, 3)


def _obj_triangles(text: str) -> np.ndarray:
    """Return the triangles (F, 3, 3) of an OBJ file's text (its polygons fanned)."""
    vertices, faces = [], []
    for line in text.splitlines():
        parts = line.split()
        if parts[:1] == ['v']:
            vertices.append([float(x) for x in parts[1:4]])
        elif parts[:1] == ['f']:
            corners = [int(part.split('/')[0]) for part in parts[1:]]
            corners = [c - 1 if c > 0 else len(vertices) + c for c in corners]
            faces += [(corners[0], corners[i], corners[i + 1])
                      for i in range(1, len(corners) - 1)]
    if not faces:
        raise ValueError('no faces in the OBJ file')
    return np.asarray(vertices, dtype=float)[np.asarray(faces)]


def read_mesh(path: str | Path, grid: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the vertices (V, 3) and triangles (F, 3) of the STL or OBJ file at `path`.

    Vertices closer than `grid` [file units] are merged (0: only equal ones), and the
    triangles that merging collapses dropped: a picture's level of detail. Raises
    ValueError for a file it cannot read.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.stl':
        triangles = _stl_triangles(path.read_bytes())
    elif suffix == '.obj':
        triangles = _obj_triangles(path.read_text(encoding='utf-8', errors='replace'))
    else:
        raise ValueError(f'{path.name}: only STL and OBJ meshes are read here')
    points = triangles.reshape(-1, 3)
    keys = np.round(points / grid) if grid > 0 else points
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    kept = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & \
        (faces[:, 0] != faces[:, 2])
    return points[first], faces[kept]
