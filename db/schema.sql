-- grm-atlas atlas schema, version 3, sqlite dialect.
-- Generated from atlas/store/models.py by scripts/dump_schema.py: do not edit by hand.

CREATE TABLE meta (
	name VARCHAR(64) NOT NULL,
	value TEXT NOT NULL,
	PRIMARY KEY (name)
);

CREATE TABLE runs (
	id INTEGER NOT NULL,
	command VARCHAR(32) NOT NULL,
	params TEXT NOT NULL,
	versions TEXT NOT NULL,
	started_at DATETIME NOT NULL,
	finished_at DATETIME,
	status VARCHAR(16) NOT NULL,
	stats TEXT,
	PRIMARY KEY (id)
);

CREATE TABLE units (
	name VARCHAR(32) NOT NULL,
	kind VARCHAR(4) NOT NULL,
	provenance VARCHAR(16) NOT NULL,
	links INTEGER NOT NULL,
	graph TEXT NOT NULL,
	gain TEXT NOT NULL,
	PRIMARY KEY (name)
);

CREATE TABLE grms (
	id INTEGER NOT NULL,
	"key" VARCHAR(64) NOT NULL,
	dof INTEGER NOT NULL,
	links INTEGER NOT NULL,
	gear_pairs INTEGER NOT NULL,
	jointed BOOLEAN NOT NULL,
	jump_over_capable BOOLEAN NOT NULL,
	pattern VARCHAR(512) NOT NULL,
	graph TEXT NOT NULL,
	run_id INTEGER,
	PRIMARY KEY (id),
	UNIQUE ("key"),
	FOREIGN KEY(run_id) REFERENCES runs (id)
);

CREATE INDEX ix_grms_jointed ON grms (dof, jointed);

CREATE INDEX ix_grms_jump ON grms (jump_over_capable, dof);

CREATE INDEX ix_grms_pattern ON grms (dof, pattern);

CREATE INDEX ix_grms_size ON grms (dof, links);

CREATE TABLE decompositions (
	id INTEGER NOT NULL,
	grm_id INTEGER NOT NULL,
	digest VARCHAR(64) NOT NULL,
	text TEXT NOT NULL,
	all_disjointed BOOLEAN NOT NULL,
	data TEXT NOT NULL,
	PRIMARY KEY (id),
	CONSTRAINT uq_decomposition UNIQUE (grm_id, digest),
	FOREIGN KEY(grm_id) REFERENCES grms (id) ON DELETE CASCADE
);

CREATE TABLE grm_units (
	grm_id INTEGER NOT NULL,
	unit VARCHAR(32) NOT NULL,
	PRIMARY KEY (grm_id, unit),
	FOREIGN KEY(grm_id) REFERENCES grms (id) ON DELETE CASCADE
);

CREATE INDEX ix_grm_units_unit ON grm_units (unit);

CREATE TABLE jump_overs (
	grm_id INTEGER NOT NULL,
	ordinal INTEGER NOT NULL,
	joint INTEGER NOT NULL,
	input INTEGER NOT NULL,
	data TEXT NOT NULL,
	PRIMARY KEY (grm_id, ordinal),
	FOREIGN KEY(grm_id) REFERENCES grms (id) ON DELETE CASCADE
);

CREATE TABLE matrix_entries (
	grm_id INTEGER NOT NULL,
	"row" INTEGER NOT NULL,
	col INTEGER NOT NULL,
	expr TEXT NOT NULL,
	cls VARCHAR(16) NOT NULL,
	PRIMARY KEY (grm_id, "row", col),
	FOREIGN KEY(grm_id) REFERENCES grms (id) ON DELETE CASCADE
);

CREATE VIEW atlas_grms AS
SELECT g.id AS grm_id, g.key, g.dof, g.links, g.gear_pairs, g.jointed, g.jump_over_capable, g.pattern,
  (SELECT json_group_array(json(r.cells)) FROM
    (SELECT e."row" AS "row",
       (SELECT json_group_array(c.expr) FROM
         (SELECT e2.expr FROM matrix_entries e2 WHERE e2.grm_id = g.id AND e2."row" = e."row" ORDER BY e2.col) c) AS cells
     FROM matrix_entries e WHERE e.grm_id = g.id AND e.col = 0 ORDER BY e."row") r) AS matrix_json,
  (SELECT json_group_array(u.unit) FROM
    (SELECT gu.unit FROM grm_units gu WHERE gu.grm_id = g.id ORDER BY gu.unit) u) AS units_json,
  (SELECT count(*) FROM decompositions d WHERE d.grm_id = g.id) AS decompositions,
  (SELECT count(*) FROM jump_overs j WHERE j.grm_id = g.id) AS jump_over_conditions,
  json_extract(g.graph, '$.inputs') AS inputs_json,
  g.graph AS graph_json
FROM grms g;

CREATE VIEW atlas_jump_overs AS
SELECT g.key, g.dof, g.links, j.ordinal, j.joint, j.input,
  (SELECT CAST(k.key AS INTEGER) FROM json_each(g.graph, '$.inputs') k WHERE k.value = j.input) AS input_column,
  json_extract(j.data, '$.ratio') AS ratio,
  json_extract(j.data, '$.condition') AS condition,
  json_extract(j.data, '$.side_conditions') AS side_conditions_json,
  json_extract(j.data, '$.later_joints') AS later_joints_json,
  j.grm_id
FROM jump_overs j JOIN grms g ON g.id = j.grm_id;

INSERT INTO meta (name, value) VALUES ('schema_version', '3');
