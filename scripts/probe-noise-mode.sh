#!/usr/bin/env bash
# scripts/probe-noise-mode.sh ENV ARGS... : one row: p1 ratio | p.25 prec recall raw adm ratio | clean adm altered
P="$(cd "$(dirname "$0")/.." && pwd)/target/release/examples/label_probe"
env=$1; shift
fa() { sed -E "s/.*admitted ([0-9.]+) ratio.*/\1/"; }
f() { sed -E "s/.*$1 ([^ ]+).*/\1/"; }
a=$(nice -n 10 $P --env $env --fb-p 1 "$@" 2>/dev/null)
b=$(nice -n 10 $P --env $env --fb-p 0.25 "$@" 2>/dev/null)
c=$(nice -n 10 $P --env $env --fb-sigma 0 "$@" 2>/dev/null)
printf '%-6s %-55s | p1 raw %s adm %s ratio %s | p.25 prec %s rec %s raw %s adm %s ratio %s | clean adm %s altered %s\n' "$env" "$*" \
 "$(echo "$a"|f raw)" "$(echo "$a"|fa)" "$(echo "$a"|f ratio)" \
 "$(echo "$b"|f precision)" "$(echo "$b"|f recall)" "$(echo "$b"|f raw)" "$(echo "$b"|fa)" "$(echo "$b"|f ratio)" \
 "$(echo "$c"|fa)" "$(echo "$c"|f 'clean altered')"
