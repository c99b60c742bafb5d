"""Small real GLB files (binary glTF 2.0) for the 3D-view tests, written by hand so that the tests
need neither the CAD extra nor the CAD model: coloured boxes, one more per design rank, so each
design's model has bytes of its own. ``install(dir)`` makes :func:`atlas.view3d.default_glb` read
``dir/<rank>.glb`` (for a `grm-atlas serve` subprocess)."""
from __future__ import annotations

import json
import struct
from pathlib import Path

COLOURS = [(0.27, 0.51, 0.71, 1.0), (1.0, 0.55, 0.0, 1.0), (0.2, 0.7, 0.3, 1.0), (0.8, 0.2, 0.2, 1.0)]

# a unit box: 8 corners, 12 triangles
_CORNERS = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
_FACES = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
          (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]


def boxes_glb(n: int, size_mm: float = 20.0) -> bytes:
    """A GLB of ``n`` boxes of ``size_mm`` side (glTF units are metres), side by side along x,
    each its own node, mesh and coloured material."""
    s = size_mm / 1000.0
    pos = b"".join(struct.pack("<3f", x * s, y * s, z * s) for x, y, z in _CORNERS)
    idx = b"".join(struct.pack("<3H", *f) for f in _FACES)
    binary = pos + idx  # both lengths are multiples of 4
    gltf = {
        "asset": {"version": "2.0", "generator": "grm-atlas tests"},
        "scene": 0,
        "scenes": [{"nodes": list(range(n))}],
        "nodes": [{"mesh": i, "name": f"link {i + 1}", "translation": [i * 1.5 * s, 0, 0]} for i in range(n)],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": i}]} for i in range(n)],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": list(COLOURS[i % len(COLOURS)]),
                                                "metallicFactor": 0.1, "roughnessFactor": 0.6}} for i in range(n)],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos), "target": 34962},
                        {"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx), "target": 34963}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3",
                       "min": [-s / 2] * 3, "max": [s / 2] * 3},
                      {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}],
    }
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def sample_glb(saved: dict, rank: int) -> bytes:
    """The make_glb of the tests: rank + 1 boxes."""
    return boxes_glb(rank + 1)


def install(folder) -> None:
    """:func:`atlas.view3d.default_glb` reads ``folder/<rank>.glb`` (written by the test)."""
    import atlas.view3d as V

    folder = Path(folder)
    V.default_glb = lambda saved, rank: (folder / f"{rank}.glb").read_bytes()
