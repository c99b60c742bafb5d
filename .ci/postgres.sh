# shellcheck shell=bash
# A throwaway local PostgreSQL for tests/test_postgres.py. Source it (". .ci/postgres.sh") from a
# bash script running as root or as a user who can run initdb; it
#   - installs the Debian packages postgresql + postgresql-client if no initdb is found (apt-get),
#   - installs the Python driver psycopg[binary] into the active Python environment,
#   - starts a private cluster in a temporary directory, listening on 127.0.0.1 only (trust
#     authentication for the local user 'atlas'), and stops and removes it when the shell exits,
#   - exports ATLAS_TEST_PG_URL=postgresql+psycopg://atlas@127.0.0.1:PORT/atlas, the one variable
#     the PostgreSQL tests read (each creates and drops a database of its own there; see
#     tests/atlas_helpers.py). Without it those tests are skipped.

_atlas_pg_fail() {
    echo "postgres.sh: $*" >&2
    return 1
}

# Every step checks its own status: the caller may source this under `|| ...`, where `set -e`
# does not apply, and the URLs must only be exported for a server that is really up.
_atlas_pg_main() {
    local t0=$SECONDS bindir
    bindir=${ATLAS_PG_BINDIR:-$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)}
    if [ -z "$bindir" ] || [ ! -x "$bindir/initdb" ]; then
        echo "postgres.sh: installing PostgreSQL (apt-get)" >&2
        local sudo=""
        [ "$(id -u)" -eq 0 ] || sudo="sudo"
        $sudo apt-get update -qq || _atlas_pg_fail "apt-get update failed" || return 1
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends postgresql postgresql-client >/dev/null \
            || _atlas_pg_fail "apt-get install postgresql failed" || return 1
        bindir=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)
        [ -n "$bindir" ] && [ -x "$bindir/initdb" ] || _atlas_pg_fail "no initdb after installing PostgreSQL" || return 1
    fi
    PIP_ROOT_USER_ACTION=ignore python -m pip install -q 'psycopg[binary]>=3.1' || _atlas_pg_fail "pip install psycopg failed" || return 1

    local run=()
    if [ "$(id -u)" -eq 0 ]; then
        id postgres >/dev/null 2>&1 || useradd --system --no-create-home postgres || _atlas_pg_fail "no user postgres" || return 1
        run=(runuser -u postgres --)  # initdb and the server refuse to run as root
    fi
    ATLAS_PG_DIR=$(mktemp -d /tmp/atlas-pg.XXXXXX) || _atlas_pg_fail "mktemp failed" || return 1
    chmod 755 "$ATLAS_PG_DIR"
    if [ "$(id -u)" -eq 0 ]; then chown postgres "$ATLAS_PG_DIR" || return 1; fi
    local port
    port=$(python -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])') || return 1
    "${run[@]}" "$bindir/initdb" -D "$ATLAS_PG_DIR/data" -U atlas -A trust -E UTF8 --no-locale >"$ATLAS_PG_DIR/initdb.log" 2>&1 \
        || _atlas_pg_fail "initdb failed: $(tail -n 3 "$ATLAS_PG_DIR/initdb.log")" || return 1
    ATLAS_PG_CTL=("${run[@]}" "$bindir/pg_ctl" -D "$ATLAS_PG_DIR/data" -m fast -w stop)
    "${run[@]}" "$bindir/pg_ctl" -D "$ATLAS_PG_DIR/data" -l "$ATLAS_PG_DIR/log" -w -t 60 \
        -o "-c listen_addresses=127.0.0.1 -p $port -k $ATLAS_PG_DIR -c fsync=off -c max_connections=50" start >/dev/null \
        || _atlas_pg_fail "the server did not start: $(tail -n 3 "$ATLAS_PG_DIR/log" 2>/dev/null)" || return 1
    "$bindir/createdb" -h 127.0.0.1 -p "$port" -U atlas atlas || _atlas_pg_fail "createdb atlas failed" || return 1
    export ATLAS_TEST_PG_URL="postgresql+psycopg://atlas@127.0.0.1:$port/atlas"
    echo "postgres.sh: PostgreSQL $("$bindir/postgres" -V | awk '{print $3}') on 127.0.0.1:$port ready in $((SECONDS - t0)) s" >&2
}

_atlas_pg_stop() {
    if [ -n "${ATLAS_PG_DIR:-}" ]; then
        if [ -n "${ATLAS_PG_CTL+x}" ]; then "${ATLAS_PG_CTL[@]}" >/dev/null 2>&1 || true; fi
        rm -rf "$ATLAS_PG_DIR"
        ATLAS_PG_DIR=""
    fi
}

trap _atlas_pg_stop EXIT
if ! _atlas_pg_main; then
    _atlas_pg_stop
    unset ATLAS_TEST_PG_URL
    return 1 2>/dev/null || exit 1
fi
