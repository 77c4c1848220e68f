#!/usr/bin/env bash
# Rebuilds harness/src/play/assets/three.min.js, the part of three.js the `play` page draws the
# Panda with, from the npm registry: three (pinned below) bundled and minified by esbuild into one
# script that defines the global THREE. The binary embeds the file (include_str!), so the page
# needs no network and no build step; run this only to change the three.js version or the list of
# names below, and commit the result.
set -euo pipefail
THREE_VERSION=0.188.0
ESBUILD_VERSION=0.28.2
cd "$(dirname "$0")/.."
out="$PWD/harness/src/play/assets/three.min.js"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
npm init -y >/dev/null
npm install --no-audit --no-fund --silent "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION"
cat > entry.js <<'JS'
export {
  WebGLRenderer, Scene, PerspectiveCamera, Mesh, Group, BoxGeometry, CylinderGeometry,
  SphereGeometry, PlaneGeometry, MeshStandardMaterial, MeshBasicMaterial, AmbientLight,
  DirectionalLight, HemisphereLight, GridHelper, Vector3, Quaternion, Euler, Color,
} from "three";
JS
./node_modules/.bin/esbuild entry.js --bundle --minify --format=iife --global-name=THREE \
    --legal-comments=eof --outfile="$out"
printf '\n// three %s, bundled by esbuild %s with scripts/bundle-three.sh\n' "$THREE_VERSION" "$ESBUILD_VERSION" >> "$out"
ls -l "$out"
