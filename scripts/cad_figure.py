#!/usr/bin/env python
"""The README's picture of the 3D model: design 1 of `grm-atlas cad --example fig3`, built by
atlas.cad from the same search, tessellated by the CAD kernel and drawn as a shaded view.

    python scripts/cad_figure.py                     # writes docs/figures/fig3-cad.png
    python scripts/cad_figure.py -o out.png --azimuth -50 --elevation 30

Needs the cad extra (pip install 'grm-atlas[cad]'). The view is orthographic; triangles are
drawn far to near (a painter's algorithm), each shaded by its normal against one light, in the
colours of the links as the drawings use them.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def view_matrix(azimuth: float, elevation: float):
    import numpy as np

    a, e = math.radians(azimuth), math.radians(elevation)
    # camera looks along -d; right r and up u span the picture plane
    d = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    r = np.array([-math.sin(a), math.cos(a), 0.0])
    u = np.cross(d, r)
    return np.stack([r, u, d])


def render(model, out: Path, azimuth: float, elevation: float, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import to_rgb

    R = view_matrix(azimuth, elevation)
    light = R.T @ np.array([-0.35, 0.55, 0.76])
    light /= np.linalg.norm(light)
    polys, colours, depth = [], [], []
    legend = {}
    for p in model.parts:
        verts, tris = p.solid.tessellate(0.05, 0.3)
        V = np.array([[v.X, v.Y, v.Z] for v in verts])
        T = np.array(tris)
        if len(T) == 0:
            continue
        P = V @ R.T
        a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 1e-12
        n = n[keep] / norm[keep, None]
        T = T[keep]
        facing = n @ R[2]
        shade = 0.35 + 0.65 * np.clip(np.abs(n @ light), 0, 1)
        base = np.array(to_rgb(p.colour))
        for t, s, f in zip(T, shade, facing):
            polys.append(P[t][:, :2])
            colours.append(tuple(np.clip(base * s, 0, 1)))
            depth.append(P[t][:, 2].mean())
        legend.setdefault(str(p.link), p.colour)
    order = np.argsort(np.array(depth), kind="stable")
    fig, ax = plt.subplots(figsize=(9, 7), dpi=130)
    pc = PolyCollection([polys[i] for i in order], facecolors=[colours[i] for i in order],
                        edgecolors=[colours[i] for i in order], linewidths=0.15, antialiased=True)
    ax.add_collection(pc)
    allp = np.concatenate(polys)
    ax.set_xlim(allp[:, 0].min() - 3, allp[:, 0].max() + 3)
    ax.set_ylim(allp[:, 1].min() - 3, allp[:, 1].max() + 3)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=10)
    handles = [plt.Line2D([], [], marker="s", linestyle="", color=c, markersize=8,
                          label=(f"link {k}" if not k.startswith("idler") else "idler"))
               for k, c in sorted(legend.items(), key=lambda kv: (not kv[0].isdigit(), int(kv[0]) if kv[0].isdigit() else 0))]
    ax.legend(handles=handles, loc="lower right", fontsize=8, frameon=False, ncol=2)
    fig.savefig(out, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", default=str(ROOT / "docs" / "figures" / "fig3-cad.png"))
    ap.add_argument("--design", type=int, default=1)
    ap.add_argument("--azimuth", type=float, default=-62.0)
    ap.add_argument("--elevation", type=float, default=24.0)
    args = ap.parse_args(argv)
    from atlas import cad
    from atlas.gears.run import run
    from atlas.model import load_example

    saved = run(load_example("fig3"), label="fig3", limit=max(1, args.design), **cad.example_request("fig3")).to_json()
    model = cad.build_model(saved, args.design)
    render(model, Path(args.out), args.azimuth, args.elevation,
           f"Fig. 3 GRM, design {args.design}: grm-atlas cad --example fig3 --design {args.design}")
    print(f"wrote {args.out}: {len(model.parts)} solids", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
