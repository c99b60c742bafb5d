#!/usr/bin/env bash
# Re-fetch the vendored 3D viewer (<model-viewer>, which bundles three.js) from the npm registry at
# the pinned version and check it against the recorded sha256 before replacing the copy in
# atlas/data/model-viewer/. The UMD build is a classic script: pages opened from file:// can load
# it (Chromium refuses ES modules there). Usage: bash scripts/vendor_viewer.sh
set -euo pipefail
cd "$(dirname "$0")/.."

VERSION=4.4.0
JS=model-viewer-umd.min.js
JS_SHA256=d785423b1d046ea84a9f59ef6cf15f3077603e1bf938b01ced9b0240691884a2
LICENSE_SHA256=cfc7749b96f63bd31c3c42b5c471bf756814053e847c10f3eb003417bc523d30
DEST=atlas/data/model-viewer

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
(cd "$tmp" && npm pack --silent "@google/model-viewer@$VERSION" >/dev/null && tar xzf google-model-viewer-$VERSION.tgz)
echo "$JS_SHA256  $tmp/package/dist/$JS" | sha256sum -c --quiet
echo "$LICENSE_SHA256  $tmp/package/LICENSE" | sha256sum -c --quiet
mkdir -p "$DEST"
cp "$tmp/package/dist/$JS" "$DEST/$JS"
cp "$tmp/package/LICENSE" "$DEST/LICENSE"
echo "vendored @google/model-viewer $VERSION into $DEST"
