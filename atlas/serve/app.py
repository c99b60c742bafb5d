"""The Datasette instance of `grm-atlas serve`: one immutable SQLite atlas named ``atlas``, the
project's metadata, the plugin of :mod:`atlas.serve.plugin`. Nothing here writes: Datasette opens
the file with ``?immutable=1`` and its query API runs SELECT statements only."""
from __future__ import annotations

from pathlib import Path

DB_NAME = "atlas"
PLUGIN_NAME = "grm-atlas"

GRM_COLUMNS = {
    "grm_id": "Row id of the GRM in the grms table.",
    "key": "Canonical key (pynauty certificate digest): the same mechanism always has the same key. Opens its page.",
    "dof": "Degrees of freedom (joints = actuators = columns of A).",
    "links": "Number of links, base included.",
    "gear_pairs": "Number of gear pairs (heavy edges).",
    "jointed": "1 when no composition of the GRM is all-disjointed (it needs a jointed unit).",
    "jump_over_capable": "1 when some entry of A can vanish under a gear-ratio condition (jump-over capable).",
    "pattern": "Zero/non-zero pattern of A, rows joints, columns inputs: 'x x x / 0 x x / 0 0 x'.",
    "matrix_json": "The structure matrix A as JSON rows of entries in ratio symbols e_k_j (rows joints, columns inputs).",
    "units_json": "The catalogue units of any decomposition, as a JSON array.",
    "decompositions": "Number of distinct unit compositions that produce the GRM.",
    "jump_over_conditions": "Number of jump-over conditions.",
    "inputs_json": "The input links in column order, as a JSON array.",
    "graph_json": "The graph in the examples' JSON schema, canonical numbering (grm-atlas analyze reads it).",
}
JUMP_COLUMNS = {
    "key": "Key of the GRM. Opens its page.",
    "ordinal": "Number of the condition within the GRM (0-based).",
    "joint": "The joint (row of A, 1-based) that becomes free of the input.",
    "input": "The input link whose column entry vanishes.",
    "input_column": "Column of that input in A (0-based, the order of inputs_json).",
    "ratio": "The gear ratio the condition is solved for.",
    "condition": "The condition: ratio = expression in the other ratios.",
    "side_conditions_json": "Conditions that must also hold (JSON array), e.g. a denominator != 0.",
    "later_joints_json": "Joints after this one still driven by the input (JSON array).",
    "grm_id": "Row id of the GRM in the grms table.",
    "dof": "Degrees of freedom.",
    "links": "Number of links.",
}

QUERIES = {
    "pattern": {
        "title": "GRMs with a structure-matrix pattern",
        "description": "Rows separated by '/', entries 0 (zero), x (non-zero), * (anything); column order is free "
                       "(columns are actuators), exactly as grm-atlas list --pattern. Example: x x x / 0 x x / 0 0 x",
        "sql": "select key, dof, links, gear_pairs, jointed, jump_over_capable, pattern, units_json from atlas_grms\n"
               "where grm_matches_pattern(pattern, :pattern)\norder by dof, links, key",
    },
    "unit": {
        "title": "GRMs using a unit",
        "description": "GRMs with some decomposition that uses the unit (e.g. JU-3), as grm-atlas list --unit.",
        "sql": "select g.key, g.dof, g.links, g.jointed, g.jump_over_capable, g.pattern, g.units_json from atlas_grms g\n"
               "where exists (select 1 from grm_units u where u.grm_id = g.grm_id and u.unit = :unit)\n"
               "order by g.dof, g.links, g.key",
    },
    "jump_over_by_size": {
        "title": "Jump-over capable GRMs by size",
        "description": "Per DOF and number of links: GRMs, jump-over capable GRMs and jump-over conditions.",
        "sql": "select dof, links, count(*) as grms, sum(jump_over_capable) as jump_over_capable,\n"
               "  sum(jump_over_conditions) as conditions\nfrom atlas_grms group by dof, links order by dof, links",
    },
    "jump_over_of_size": {
        "title": "Jump-over conditions of the GRMs of one size",
        "description": "Every jump-over condition of the GRMs with the given DOF and number of links.",
        "sql": "select key, joint, input, input_column, condition, side_conditions_json from atlas_jump_overs\n"
               "where dof = :dof and links = :links order by key, ordinal",
    },
}


def metadata(store_url: str) -> dict:
    return {
        "title": "grm-atlas: geared robot manipulators",
        "description": "Every geared robot manipulator (Chen & Huang 2001) up to a DOF and number of links, one row per "
                       "mechanism: structure matrix, units, jump-over. Served read-only. Each key opens the GRM's page "
                       "(/-/grm/KEY: drawing, matrix, conditions, decompositions).",
        "license": "MIT",
        "source": "grm-atlas",
        "databases": {
            DB_NAME: {
                "description": "The atlas (schema version 3). Start with the views atlas_grms and atlas_jump_overs.",
                "tables": {
                    "atlas_grms": {
                        "description": "One row per GRM, its structure matrix as JSON.",
                        "columns": GRM_COLUMNS,
                        "facets": ["dof", "links", "jointed", "jump_over_capable", {"array": "units_json"}],
                        "sort": "links",
                    },
                    "atlas_jump_overs": {
                        "description": "One row per jump-over condition: the joint that becomes free of an input.",
                        "columns": JUMP_COLUMNS,
                        "facets": ["dof", "links", "joint", "input_column"],
                    },
                    "grms": {"description": "The GRMs (the table the views read)."},
                    "runs": {"hidden": True},
                    "meta": {"hidden": True},
                },
                "queries": QUERIES,
            }
        },
        "plugins": {PLUGIN_NAME: {"store_url": store_url}},
    }


def build(path: str, store_url: str, models=()):
    """The Datasette app for the atlas file at ``path`` (``store_url``: its read-only SQLAlchemy URL,
    which the plugin's pages read GRM records through); ``models`` (:class:`atlas.view3d.DesignModel`)
    are shown on their GRMs' pages."""
    from datasette.app import Datasette
    from datasette.database import Database
    from datasette.plugins import pm

    from . import plugin

    if not pm.is_registered(plugin):
        pm.register(plugin, name=PLUGIN_NAME)
    ds = Datasette(
        metadata=metadata(store_url),
        template_dir=str(Path(__file__).parent / "templates"),
        settings={"sql_time_limit_ms": 20000, "facet_time_limit_ms": 2000, "default_page_size": 50},
    )
    ds.add_database(Database(ds, path=str(path), is_mutable=False), name=DB_NAME)
    plugin.set_models(ds, models)
    return ds
