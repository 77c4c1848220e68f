#!/usr/bin/env bash
# A screenshot of the `play` page with the robot supervisor (medium feedback noise) in headless
# Chromium (Debian's `chromium`): scripts/play-screenshot.sh ENV OUT.png [SECONDS]
# e.g. scripts/play-screenshot.sh panda docs/play-panda.png 30   (docs/play.md's picture)
# Builds nothing: uses target/release/consistency-il (or $CIL). The page is captured SECONDS
# (default 30) after the server printed its URL, once its episodes and decisions have begun.
set -euo pipefail
env=${1:?usage: play-screenshot.sh lander|panda OUT.png [SECONDS]}
out=${2:?usage: play-screenshot.sh lander|panda OUT.png [SECONDS]}
wait=${3:-30}
cil=${CIL:-target/release/consistency-il}
tmp=$(mktemp -d)
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$tmp"' EXIT
"$cil" play --env "$env" --robot-supervisor medium --seed 1000 --port 0 --out "$tmp/session.jsonl" \
    >"$tmp/url" 2>"$tmp/log" &
server=$!
for _ in $(seq 300); do grep -q '^http://' "$tmp/url" && break; sleep 1; done
url=$(grep -m1 '^http://' "$tmp/url")
sleep "$wait"
/usr/bin/chromium --headless --no-sandbox --disable-gpu --user-data-dir="$tmp/profile" \
    --window-size=1280,800 --timeout=5000 --screenshot="$out" "$url" 2>/dev/null
echo "wrote $out from $url"
