"""A `MitsubaSpec` written as a Mitsuba 3 XML scene file, with its meshes (PLY) and density
grids (Mitsuba's .vol) beside it.

The XML holds what `MitsubaSpec.to_dict` gives `mi.load_dict`, so `mi.load_file` reads the
same scene, and `beamviz import` reads it back (the round trip its tests check).
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from beamviz.accuracy.mitsuba_scene import MitsubaSpec, write_ply

# The XML tag of each plugin type the converter writes.
CATEGORY = {
    "volpath": "integrator", "perspective": "sensor", "thinlens": "sensor", "hdrfilm": "film",
    "independent": "sampler", "box": "rfilter", "point": "emitter", "spot": "emitter",
    "directional": "emitter", "rectangle": "shape", "sphere": "shape", "cube": "shape",
    "ply": "shape", "obj": "shape", "twosided": "bsdf", "diffuse": "bsdf", "conductor": "bsdf",
    "dielectric": "bsdf", "null": "bsdf", "homogeneous": "medium", "heterogeneous": "medium",
    "isotropic": "phase", "hg": "phase", "gridvolume": "volume",
}


def write_vol(path: Path, grid: np.ndarray) -> None:
    """Mitsuba's binary grid format (version 3, float32, one channel) of an (nx, ny, nz)
    grid; the file stores x fastest. Its bounding box is the unit cube (`to_world` places it)."""
    grid = np.asarray(grid, np.float32)
    nx, ny, nz = grid.shape
    header = b"VOL" + bytes([3]) + struct.pack("<iiiii", 1, nx, ny, nz, 1)
    header += struct.pack("<6f", 0, 0, 0, 1, 1, 1)
    path.write_bytes(header + np.ascontiguousarray(grid.transpose(2, 1, 0)).astype("<f4")
                     .tobytes())


def _numbers(values) -> str:
    return ", ".join(repr(float(v)) for v in np.ravel(values))


def write_xml(spec: MitsubaSpec, path: str | Path) -> Path:
    """Write `spec` as the Mitsuba 3 scene file `path`; meshes and grids go beside it as
    mesh<k>.ply and volume<k>.vol. Returns `path`."""
    path = Path(path)
    folder = path.parent

    def prop(parent: ET.Element, name: str, value: Any) -> None:
        if isinstance(value, dict) and "__matrix__" in value:
            transform = ET.SubElement(parent, "transform", name=name)
            ET.SubElement(transform, "matrix", value=_numbers(value["__matrix__"]))
        elif isinstance(value, dict) and "__volume__" in value:
            file = f"volume{value['__volume__']}.vol"
            write_vol(folder / file, spec.volumes[value["__volume__"]])
            ET.SubElement(parent, "string", name="filename", value=file)
        elif isinstance(value, dict) and value["type"] == "rgb":
            ET.SubElement(parent, "rgb", name=name, value=_numbers(value["value"]))
        elif isinstance(value, dict) and value["type"] == "ref":
            ET.SubElement(parent, "ref", name=name, id=value["id"])
        elif isinstance(value, dict):
            plugin(parent, value, name=name)
        elif isinstance(value, bool):
            ET.SubElement(parent, "boolean", name=name, value=str(value).lower())
        elif isinstance(value, int):
            ET.SubElement(parent, "integer", name=name, value=str(value))
        elif isinstance(value, float):
            ET.SubElement(parent, "float", name=name, value=repr(value))
        elif isinstance(value, str):
            ET.SubElement(parent, "string", name=name, value=value)
        else:  # 3 numbers: positions and centres
            ET.SubElement(parent, "point", name=name, value=_numbers(value))

    def plugin(parent: ET.Element, node: dict[str, Any], **attrs: str) -> None:
        element = ET.SubElement(parent, CATEGORY[node["type"]], type=node["type"], **attrs)
        if "__mesh__" in node:
            k = node["__mesh__"]
            file = f"mesh{k}.ply"
            write_ply(folder / file, spec.meshes[k],
                      spec.mesh_normals[k] if spec.mesh_normals else None)
            ET.SubElement(element, "string", name="filename", value=file)
        for name, value in node.items():
            if name not in ("type", "__mesh__"):
                prop(element, name, value)

    root = ET.Element("scene", version="3.0.0")
    for key, node in spec.scene.items():
        if key != "type":
            # Top-level objects carry their key as id: media are referenced by it.
            plugin(root, node, id=key)
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
