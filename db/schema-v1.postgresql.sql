-- grm-atlas atlas schema, version 1, postgresql dialect.
-- Generated from atlas/store/models.py by scripts/dump_schema.py: do not edit by hand.

CREATE TABLE meta (
	name VARCHAR(64) NOT NULL,
	value TEXT NOT NULL,
	PRIMARY KEY (name)
);

CREATE TABLE runs (
	id SERIAL NOT NULL,
	command VARCHAR(32) NOT NULL,
	params TEXT NOT NULL,
	versions TEXT NOT NULL,
	started_at TIMESTAMP WITHOUT TIME ZONE NOT NULL,
	finished_at TIMESTAMP WITHOUT TIME ZONE,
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
	id SERIAL NOT NULL,
	key VARCHAR(64) NOT NULL,
	dof INTEGER NOT NULL,
	links INTEGER NOT NULL,
	gear_pairs INTEGER NOT NULL,
	jointed BOOLEAN NOT NULL,
	jump_over BOOLEAN NOT NULL,
	pattern VARCHAR(512) NOT NULL,
	graph TEXT NOT NULL,
	run_id INTEGER,
	PRIMARY KEY (id),
	UNIQUE (key),
	FOREIGN KEY(run_id) REFERENCES runs (id)
);

CREATE INDEX ix_grms_jointed ON grms (dof, jointed);

CREATE INDEX ix_grms_jump ON grms (jump_over, dof);

CREATE INDEX ix_grms_pattern ON grms (dof, pattern);

CREATE INDEX ix_grms_size ON grms (dof, links);

CREATE TABLE decompositions (
	id SERIAL NOT NULL,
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
	row INTEGER NOT NULL,
	col INTEGER NOT NULL,
	expr TEXT NOT NULL,
	cls VARCHAR(16) NOT NULL,
	PRIMARY KEY (grm_id, row, col),
	FOREIGN KEY(grm_id) REFERENCES grms (id) ON DELETE CASCADE
);

INSERT INTO meta (name, value) VALUES ('schema_version', '1');
