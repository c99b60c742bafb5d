"""`grm-atlas serve`: the atlas in Datasette (optional extra ``serve``), read-only.

A front end like the CLI (serve -> store -> core): :mod:`.app` builds the Datasette instance
(immutable database, the project's metadata: descriptions, facets, canned queries) and
:mod:`.plugin` is its plugin (a page per GRM at /-/grm/KEY, its drawing and JSON, the SQL function
``grm_matches_pattern``, links from every key to its page)."""
