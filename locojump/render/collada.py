"""Triangle meshes from the Collada (.dae) files of example-robot-data's Go2 visuals.

MuJoCo reads STL and OBJ but not Collada, and the Go2's coloured visual meshes ship only as .dae
(Blender exports: one geometry per file, one <triangles> block per material, node matrices that turn
Blender's Y-up mesh into the URDF's Z-up link frame). This reads exactly that subset with the standard
library and numpy, so rendering needs no mesh library; anything outside it is a one-line error.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from locojump.errors import LocoJumpError

_NS = {"c": "http://www.collada.org/2005/11/COLLADASchema"}


@dataclass(frozen=True)
class MeshPart:
    """One material's triangles of a mesh, in the file's root frame (node matrices applied)."""

    vertices: np.ndarray   # [V, 3] float64, metres
    faces: np.ndarray      # [F, 3] int32 indices into vertices
    rgba: np.ndarray       # [4] the material's diffuse colour


def _floats(element: ET.Element | None) -> np.ndarray:
    if element is None or element.text is None:
        return np.zeros(0)
    return np.array(element.text.split(), dtype=float)


def _by_id(root: ET.Element, tag: str) -> dict[str, ET.Element]:
    return {e.get("id"): e for e in root.iter(f"{{{_NS['c']}}}{tag}")}


def _material_colors(root: ET.Element) -> dict[str, np.ndarray]:
    """Material id -> diffuse rgba (grey when the effect has no plain colour, e.g. a texture)."""
    effects = _by_id(root, "effect")
    colors = {}
    for mat_id, material in _by_id(root, "material").items():
        rgba = np.array([0.5, 0.5, 0.5, 1.0])
        inst = material.find("c:instance_effect", _NS)
        effect = effects.get((inst.get("url") or "").lstrip("#")) if inst is not None else None
        if effect is not None:
            color = effect.find(".//c:diffuse/c:color", _NS)
            if color is not None and len(_floats(color)) == 4:
                rgba = _floats(color)
        colors[mat_id] = rgba
    return colors


def _positions(mesh: ET.Element, path: Path) -> dict[str, np.ndarray]:
    """<vertices> id -> [V, 3] positions (the VERTEX input of <triangles> names the <vertices> element)."""
    sources = {s.get("id"): _floats(s.find("c:float_array", _NS)) for s in mesh.findall("c:source", _NS)}
    out = {}
    for vertices in mesh.findall("c:vertices", _NS):
        for inp in vertices.findall("c:input", _NS):
            if inp.get("semantic") == "POSITION":
                flat = sources.get((inp.get("source") or "").lstrip("#"))
                if flat is None or flat.size % 3:
                    raise LocoJumpError(f"{path.name}: vertex positions {inp.get('source')} are not xyz triples")
                out[vertices.get("id")] = flat.reshape(-1, 3)
    return out


def _triangles(block: ET.Element, positions: dict[str, np.ndarray], path: Path) -> tuple[np.ndarray, np.ndarray]:
    inputs = block.findall("c:input", _NS)
    stride = 1 + max(int(i.get("offset", 0)) for i in inputs)
    vertex = next((i for i in inputs if i.get("semantic") == "VERTEX"), None)
    if vertex is None:
        raise LocoJumpError(f"{path.name}: a <{block.tag.split('}')[1]}> block has no VERTEX input")
    verts = positions[(vertex.get("source") or "").lstrip("#")]
    index = np.array((block.findtext("c:p", "", _NS)).split(), dtype=np.int64)
    if block.tag.endswith("polylist"):
        vcount = np.array(block.findtext("c:vcount", "", _NS).split(), dtype=np.int64)
        if (vcount != 3).any():
            raise LocoJumpError(f"{path.name}: only triangulated polylists are supported (re-export triangulated)")
    faces = index.reshape(-1, stride)[:, int(vertex.get("offset", 0))].reshape(-1, 3)
    if faces.size and (faces.max() >= len(verts) or faces.min() < 0):
        raise LocoJumpError(f"{path.name}: triangle indices run past the {len(verts)} vertices")
    return verts, faces.astype(np.int32)


def _walk(node: ET.Element, parent: np.ndarray):
    """(node, world matrix) for every node under `node`, parents' matrices applied first."""
    matrix = parent
    for element in node:
        tag = element.tag.split("}")[1]
        if tag == "matrix":
            matrix = matrix @ _floats(element).reshape(4, 4)   # Collada matrices are row-major
        elif tag in ("translate", "rotate", "scale"):
            raise LocoJumpError(f"<{tag}> node transforms are not supported; export with <matrix>")
    yield node, matrix
    for child in node.findall("c:node", _NS):
        yield from _walk(child, matrix)


def read_collada(path: str | Path) -> list[MeshPart]:
    """The triangles of every geometry instanced in the file's scene, one part per material."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise LocoJumpError(f"cannot read Collada mesh {path}: {e}") from e
    unit = root.find("c:asset/c:unit", _NS)
    scale = float(unit.get("meter", 1.0)) if unit is not None else 1.0
    colors = _material_colors(root)
    geometries = _by_id(root, "geometry")
    parts = []
    for scene in root.iter(f"{{{_NS['c']}}}visual_scene"):
        for top in scene.findall("c:node", _NS):
            for node, matrix in _walk(top, np.eye(4)):
                for inst in node.findall("c:instance_geometry", _NS):
                    geometry = geometries.get((inst.get("url") or "").lstrip("#"))
                    mesh = geometry.find("c:mesh", _NS) if geometry is not None else None
                    if mesh is None:
                        continue
                    bound = {m.get("symbol"): (m.get("target") or "").lstrip("#")
                             for m in inst.iter(f"{{{_NS['c']}}}instance_material")}
                    positions = _positions(mesh, path)
                    for block in [*mesh.findall("c:triangles", _NS), *mesh.findall("c:polylist", _NS)]:
                        verts, faces = _triangles(block, positions, path)
                        used = np.unique(faces)          # keep only this material's vertices
                        remap = np.full(len(verts), -1, dtype=np.int32)
                        remap[used] = np.arange(len(used), dtype=np.int32)
                        xyz = verts[used] @ matrix[:3, :3].T + matrix[:3, 3]
                        material = bound.get(block.get("material"), block.get("material"))
                        parts.append(MeshPart(scale * xyz, remap[faces], colors.get(material, np.array(
                            [0.5, 0.5, 0.5, 1.0]))))
    if not parts:
        raise LocoJumpError(f"{path.name}: no triangle meshes found in its visual scene")
    return parts
