#!/usr/bin/env bash
# Do the `avx512` build's results equal the default build's? Run on a CPU with AVX-512.
#
#   scripts/avx512-check.sh [OUT_DIR]
#
# Builds the binary twice (default, and `--features harness/avx512` in target/avx512), runs the
# same 12 learning runs with both (both environments; BC, ThriftyDAgger, every Consistency-IL
# variant with the consensus and the paper rule, the paper's LSTM encoder, the oracle, recorded
# noise, p 0.25 and clean feedback) and compares each pair of result JSONs without `wall_seconds`
# and `provenance`; then the same for the 68 runs of the quick ablation. Prints one line per run
# (and a count for the ablation) and exits non-zero when any pair differs. About 2 release builds
# plus 4 minutes of runs on 2 cores.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
out="${1:-/tmp/consistency-il-avx512-check}"
mkdir -p "$out/default" "$out/avx512"

if ! grep -q avx512f /proc/cpuinfo 2>/dev/null; then
    echo "note: this CPU has no AVX-512, so both builds run the same AVX2 kernels" >&2
fi
cd "$root"
cargo build --release -p harness --bin consistency-il >&2
CARGO_TARGET_DIR="$root/target/avx512" cargo build --release -p harness --features avx512 \
    --bin consistency-il >&2
default_bin="$root/target/release/consistency-il"
avx512_bin="$root/target/avx512/release/consistency-il"

# Compares two result JSONs without `wall_seconds` and `provenance` (prints `same` or the keys that
# differ, no newline), or two folders of them file by file (prints a count and each difference).
# Exits non-zero on any difference, or on a folder without results.
compare="$out/compare.py"
cat > "$compare" <<'PY'
import glob, json, os, sys


def differing_keys(path_a, path_b):
    a, b = (json.load(open(p)) for p in (path_a, path_b))
    for r in (a, b):
        r.pop("wall_seconds", None)
        r.pop("provenance", None)
    return [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)], a["config"]


a_path, b_path = sys.argv[1:3]
if not os.path.isdir(a_path):
    diff, _ = differing_keys(a_path, b_path)
    print("same" if not diff else "DIFFERENT in " + ", ".join(diff), end="")
    sys.exit(1 if diff else 0)
same, different = 0, []
for path in sorted(glob.glob(os.path.join(a_path, "*.json"))):
    name = os.path.basename(path)
    if name == "plan.json":
        continue
    diff, c = differing_keys(path, os.path.join(b_path, name))
    if diff:
        different.append(f"{name} ({c['env']} {c['method']}, {c.get('rule')} rule, seed {c['seed']})")
    else:
        same += 1
print(f"quick ablation: {same} same, {len(different)} different")
for d in different:
    print("  DIFFERENT " + d)
sys.exit(1 if different or same == 0 else 0)
PY

runs=(
    "--env panda --method thrifty --seed 1"
    "--env lander --method thrifty --seed 1"
    "--env panda --method bc --seed 2"
    "--env lander --method bc --seed 2"
    "--env panda --method full --seed 3"
    "--env lander --method full --seed 3"
    "--env panda --method full --rule paper --seed 1"
    "--env lander --method full --rule paper --seed 1"
    "--env panda --method no-requery --noise-semantics recorded --seed 4"
    "--env lander --method similarity-only --feedback-p 0.25 --seed 4"
    "--env panda --method oracle --seed 5"
    "--env lander --method full --requery expert --feedback-noise none --seed 5"
)
status=0
for i in "${!runs[@]}"; do
    # shellcheck disable=SC2086
    "$default_bin" run ${runs[$i]} --out "$out/default/$i.json" >/dev/null 2>&1
    # shellcheck disable=SC2086
    "$avx512_bin" run ${runs[$i]} --out "$out/avx512/$i.json" >/dev/null 2>&1
    if python3 "$compare" "$out/default/$i.json" "$out/avx512/$i.json"; then echo "  ${runs[$i]}"; else echo "  ${runs[$i]}"; status=1; fi
done

# The quick ablation (68 runs: both environments, every method of the ablation, the paper rule
# with its LSTM encoder, executed and recorded noise), compared file by file. On 2026-12-23 it
# found the one difference the 12 runs above missed (the encoder's one-segment products).
for build in default avx512; do
    bin="$default_bin"
    [ "$build" = avx512 ] && bin="$avx512_bin"
    rm -rf "$out/$build-ablation"
    mkdir -p "$out/$build-ablation"
    (cd "$out/$build-ablation" && "$bin" reproduce ablation --profile quick --jobs 2 >/dev/null 2>&1)
done
python3 "$compare" "$out/default-ablation/results/ablation" "$out/avx512-ablation/results/ablation" ||
    status=1
exit $status
