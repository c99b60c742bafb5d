"""Clashes between the solids of different links, found by the CAD kernel (OCP's Boolean common
and its exact distance), apart from the layout that placed them.

Two solids of different links clash when their common part has a volume above
``VOLUME_TOL_MM3``. Meshing gears must not clash either, and must keep a gap: their smallest
distance (the backlash, along the surfaces) must be above ``BACKLASH_TOL_MM``. Solids whose
bounding boxes, grown by ``BOX_TOL_MM``, do not meet are not compared further."""
from __future__ import annotations

from dataclasses import dataclass

VOLUME_TOL_MM3 = 1e-6
BACKLASH_TOL_MM = 1e-4
BOX_TOL_MM = 0.01


@dataclass(frozen=True)
class Clash:
    a: str
    link_a: object
    b: str
    link_b: object
    volume_mm3: float
    meshing: bool = False
    distance_mm: float | None = None

    def text(self) -> str:
        if self.meshing and self.volume_mm3 <= VOLUME_TOL_MM3:
            return (f"{self.a} (link {self.link_a}) and {self.b} (link {self.link_b}) mesh with no backlash "
                    f"(distance {self.distance_mm:.3g} mm)")
        return (f"{self.a} (link {self.link_a}) and {self.b} (link {self.link_b}) intersect "
                f"({self.volume_mm3:.3g} mm^3)")

    def to_json(self) -> dict:
        return {"a": self.a, "link_a": self.link_a, "b": self.b, "link_b": self.link_b,
                "volume_mm3": round(self.volume_mm3, 6), "meshing": self.meshing,
                "distance_mm": None if self.distance_mm is None else round(self.distance_mm, 6)}


def _boxes_meet(p, q) -> bool:
    a, b = p.bounding_box(), q.bounding_box()
    t = BOX_TOL_MM
    return (a.min.X - t <= b.max.X and b.min.X - t <= a.max.X and a.min.Y - t <= b.max.Y and b.min.Y - t <= a.max.Y
            and a.min.Z - t <= b.max.Z and b.min.Z - t <= a.max.Z)


def common_volume(p, q) -> float:
    """Volume of the common part of two solids (0 when they only touch)."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Common
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    op = BRepAlgoAPI_Common(p.wrapped, q.wrapped)
    op.Build()
    if not op.IsDone():
        raise RuntimeError("the CAD kernel's Boolean common failed")
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(op.Shape(), props)
    return abs(props.Mass())


def clashes(parts, meshes, progress=None) -> list[Clash]:
    """Every pair of solids of different links that intersect, and every meshing pair with no gap.
    ``parts`` have ``name``, ``link`` and ``solid``; ``meshes`` are pairs of part names."""
    meshing = {frozenset((a, b)) for a, b, *_ in meshes}
    out = []
    n = len(parts)
    for i in range(n):
        for j in range(i + 1, n):
            p, q = parts[i], parts[j]
            if p.link == q.link:
                continue
            if progress is not None:
                progress()
            is_mesh = frozenset((p.name, q.name)) in meshing
            if not _boxes_meet(p.solid, q.solid):
                continue
            v = common_volume(p.solid, q.solid)
            dist = None
            if is_mesh and v <= VOLUME_TOL_MM3:
                dist = p.solid.distance_to(q.solid)
                if dist > BACKLASH_TOL_MM:
                    continue
            elif v <= VOLUME_TOL_MM3:
                continue
            out.append(Clash(p.name, p.link, q.name, q.link, v, is_mesh, dist))
    return out
