"""Enumeration of GRMs from units (docs/THEORY.md sections 4 and 6), as small stages, one module each:

``params`` (the run's parameters, the unit sets)
-> ``items``: ``mtl_items`` (every admissible MTL or jointed pair within the link budget)
-> ``generate``: ``candidates`` (multisets of items of total width n, pruned by the budget while
generated; ``Completions`` counts a subtree of them without walking it)
-> ``evaluate``: ``evaluate_candidate`` (compose, validate, check unit-by-unit against Tsai at an
exact random point, canonical key)
-> ``records``: ``symbolic_record`` (a new key's :class:`GRMRecord`; records and their transport
between processes)
-> ``shards``: ``run_shard`` over ``tasks_for`` on local processes or Dask, then ``merge`` (one
record per key, every composition kept as a decomposition).

``enumerate_grms(dof, max_links, ...)`` runs the pipeline and yields :class:`GRMRecord` objects in a
deterministic order; no database is involved. Each stage imports only the ones before it; this
package re-exports what the rest of grm-atlas uses (``from atlas.enumerate import GRMRecord``).
"""
from __future__ import annotations

from .evaluate import Candidate, MismatchError, _hall_ok, evaluate_candidate
from .generate import Completions, Generator, candidates, free_joints
from .items import (DIRECT_DRIVE, ItemInfo, _item_sort, completion_costs, completion_table, item_levels,
                    mtl_items)
from .params import JOINTED_CHOICES, MAX_DOF, UNIT_SETS, Params, parse_dof, unit_names
from .records import (GRMRecord, PackedRecord, PackedRecords, canonical_rename, decomposition_json, pack_record,
                      symbolic_record)
from .shards import (Shard, Stats, _items, _partition, enumerate_grms, iter_parts, merge, plan, pruned_cuts,
                     run_shard, start_parts, tasks_for)

# (the tests and scripts also import _hall_ok, _item_sort, _items and _partition from here)
__all__ = [
    "UNIT_SETS", "JOINTED_CHOICES", "MAX_DOF", "Params", "parse_dof", "unit_names",
    "ItemInfo", "DIRECT_DRIVE", "mtl_items", "completion_table", "completion_costs", "item_levels",
    "Completions", "Generator", "candidates", "free_joints",
    "MismatchError", "Candidate", "evaluate_candidate",
    "GRMRecord", "PackedRecord", "PackedRecords", "pack_record", "decomposition_json", "canonical_rename",
    "symbolic_record",
    "Stats", "Shard", "plan", "pruned_cuts", "run_shard", "merge", "tasks_for", "iter_parts", "start_parts",
    "enumerate_grms",
]
