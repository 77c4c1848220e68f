#!/usr/bin/env bash
# The DART check's peer (issue 29, item 1): demos collected on panda-gym 3.0.7 with the project's
# expert rules and executed noise sigma, labelled with the clean action, the harness's BC trained on
# them (`--example dart_check -- --train-file`, Panda defaults), evaluated on panda-gym without noise.
#
#   scripts/dart-check-peer.sh [--demos 30,100] [--sigmas 0,0.1,0.3,0.5] [--seeds 1000,1001] [--labels clean|executed] [--xy-tol 0.01]
#
# Needs a venv with panda-gym (PARITY_VENV, default /tmp/consistency-il-parity-venv, as
# scripts/parity.sh makes) and a built example (CARGO_TARGET_DIR honoured). Prints one line per point:
# N sigma seed expert-success learner-success furthest-milestones, and the label mixture over the
# cube in the demos (steps with the grasp target < 2 cm in xy and 1.5-6 cm above the cube centre:
# how many the expert labels "descend", and the mean clean z action).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
py="${PARITY_VENV:-/tmp/consistency-il-parity-venv}/bin/python"
target="${CARGO_TARGET_DIR:-$root/target}"
demos=30,100 sigmas=0,0.1,0.3,0.5 seeds=1000,1001 labels=clean xy_tol=0.01
while [ $# -gt 0 ]; do
    case "$1" in
        --demos) demos="$2"; shift 2 ;;
        --sigmas) sigmas="$2"; shift 2 ;;
        --seeds) seeds="$2"; shift 2 ;;
        --labels) labels="$2"; shift 2 ;;
        --xy-tol) xy_tol="$2"; shift 2 ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
(cd "$root" && cargo build --quiet --release -p harness --example dart_check)
work="$(mktemp -d /tmp/dart-peer.XXXXXX)"
trap 'rm -rf "$work"' EXIT
echo "N sigma seed labels expert_success learner_success furthest near_cube"
for n in ${demos//,/ }; do
    for s in ${sigmas//,/ }; do
        for seed in ${seeds//,/ }; do
            "$py" "$here/dart_check_peer.py" collect --demos "$n" --sigma "$s" --seed "$seed" --xy-tol "$xy_tol" --out "$work/d.json" >"$work/c.txt" 2>/dev/null
            "$target/release/examples/dart_check" --train-file "$work/d.json" --save "$work/p.safetensors" --seeds "$seed" --labels "$labels" 2>/dev/null
            ev="$("$py" "$here/dart_check_peer.py" eval --weights "$work/p.safetensors" --episodes 50 --seed "$seed" 2>/dev/null | tail -1)"
            near="$("$py" - "$work/d.json" "$xy_tol" <<'EOF'
import json, sys
import numpy as np
d = json.load(open(sys.argv[1]))
x = np.array(d["pobs"], dtype=np.float32).reshape(-1, 22)
a = np.array(d["clean"], dtype=np.float32).reshape(-1, 4)
ee, w, c = x[:, 0:3], x[:, 6], x[:, 7:10]
xy = np.linalg.norm(ee[:, :2] - c[:, :2], axis=1)
above = ee[:, 2] - c[:, 2]
holding = (np.linalg.norm(ee - c, axis=1) < 0.02) & (w > 0.03) & (w < 0.05)
m = (xy < 0.02) & (above >= 0.015) & (above < 0.06)
descend = m & ~holding & (xy <= float(sys.argv[2])) & (above > 0.01)
print(f"{m.sum()} steps, {100 * descend.sum() / max(m.sum(), 1):.0f}% descend, mean a_z {a[m, 2].mean() if m.any() else 0:+.2f}")
EOF
)"
            echo "$n $s $seed $labels $(tail -1 "$work/c.txt" | sed 's/.*expert success //') $ev | $near"
        done
    done
done
