"""Gear-train design (docs/GEARS.md): from a wanted structure matrix to tooth numbers, gear kinds,
idlers and shared gears. ``model`` the gear pairs, groups and the design record; ``solve`` the
CP-SAT search; ``check`` the exact check every returned design passes."""
