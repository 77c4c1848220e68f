#!/usr/bin/env bash
# Noisy-control parity: the plain P-controller expert on panda-gym's PandaPickAndPlace-v3 and
# Gymnasium's heuristic on LunarLanderContinuous, with executed clipped Gaussian action noise,
# side by side with this project's Rapier environments.
#
#   scripts/parity.sh [--episodes N] [--seed S] [--sigmas 0,0.1,0.3,0.5] [--env panda|lander|both]
#                     [--expert plain|project] [--wind W --turbulence T]
#
# Creates a Python venv (default /tmp/consistency-il-parity-venv, override with PARITY_VENV),
# pip-installs panda-gym and gymnasium[box2d] from PyPI into it, runs the reference side there and
# this project's side with `cargo run --release -p harness --example noisy_expert_curve`, and
# prints both curves. `--wind`/`--turbulence` (lander only; default 0, calm) compare the windy lander
# (Gymnasium's enable_wind with that wind_power / turbulence_power). Not part of CI: it downloads packages. About 1.5 minutes on 2 cores once the
# venv exists (200 episodes per noise level; panda-gym runs ~500 steps/s).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
venv="${PARITY_VENV:-/tmp/consistency-il-parity-venv}"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
    echo "creating venv $venv" >&2
    "$python" -m venv "$venv"
fi
if ! "$venv/bin/python" -c 'import panda_gym, gymnasium' 2>/dev/null; then
    echo "installing panda-gym and gymnasium[box2d] into $venv" >&2
    "$venv/bin/pip" install --quiet panda-gym >&2
    # Box2D is only needed for the lander reference; the script reports our side alone without it.
    "$venv/bin/pip" install --quiet 'gymnasium[box2d]' >&2 || echo "gymnasium[box2d] did not install: no lander reference" >&2
fi

ours="$(mktemp /tmp/parity-ours.XXXXXX.json)"
trap 'rm -f "$ours"' EXIT

# Arguments shared by both sides (both accept the same flags).
echo "this project (Rapier) ..." >&2
(cd "$root" && cargo run --quiet --release -p harness --example noisy_expert_curve -- "$@" --json) >"$ours"
echo "reference (panda-gym / Gymnasium) ..." >&2
"$venv/bin/python" "$here/parity.py" "$@" --ours "$ours"
