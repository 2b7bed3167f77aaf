#!/bin/sh
# Per-step instruction counts of the warm controller step along the loops of
# `examples/warm_step_stats.rs` (the three Section VI starts, 60 steps, five passes), counted
# by valgrind's callgrind: one dump after every `Controller::step_report`, the cold first step
# of every loop left out. Instruction counts do not depend on the machine's load, so the
# ratios the README quotes from wall-clock runs (noisy / noise-free median, p99 / median,
# max / median) can be checked without its noise. Needs valgrind (Debian: `apt install
# valgrind`); slow (callgrind runs the loops about 50x slower, the cold multistarts included).
#
#   benches/warm_step_instructions.sh [--noise "S1 S2 ..."] [N ...]
#
# Defaults: N = 1 5, noise levels "0 1e-2". Prints one row per (N, sigma): the median, p90,
# p99 and max instructions of a warm step (thousands) and p99 and max relative to the median,
# then the noisy / noise-free ratio of the medians. Builds the example in release mode first.
set -eu
noise="0 1e-2"
if [ "${1:-}" = "--noise" ]; then
    noise=$2
    shift 2
fi
horizons=${*:-1 5}
command -v valgrind >/dev/null || { echo "valgrind not found" >&2; exit 1; }
cd "$(dirname "$0")/.."
cargo build --release --quiet --example warm_step_stats
bin=target/release/examples/warm_step_stats
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '%4s %7s %6s %9s %9s %9s %9s %8s %8s\n' N sigma steps "median k" "p90 k" "p99 k" "max k" p99/med max/med
for n in $horizons; do
    base=""
    for s in $noise; do
        dir="$tmp/n$n-s$s"
        mkdir -p "$dir"
        valgrind --tool=callgrind --callgrind-out-file="$dir/cg" --dump-instr=no \
            --dump-after='*Controller*step_report*' "$bin" --noise "$s" "$n" >/dev/null 2>&1
        # parts 1, 2, ... are the dumps after each step in order (the last file, without a
        # part number, is the remainder at exit); the step count of part i is i - 1 mod 60
        i=1
        while [ -f "$dir/cg.$i" ]; do
            if [ $(((i - 1) % 60)) -ne 0 ]; then
                grep -m 1 -E '^(summary|totals):' "$dir/cg.$i" | awk '{ print $2 }'
            fi
            i=$((i + 1))
        done | sort -n >"$dir/counts"
        row=$(awk -v n="$n" -v s="$s" '
            { v[NR] = $1 }
            END {
                if (NR == 0) { print "no steps counted" > "/dev/stderr"; exit 1 }
                med = v[int((NR - 1) * 0.5 + 0.5) + 1]
                p90 = v[int((NR - 1) * 0.9 + 0.5) + 1]
                p99 = v[int((NR - 1) * 0.99 + 0.5) + 1]
                max = v[NR]
                printf "%4d %7s %6d %9.0f %9.0f %9.0f %9.0f %8.2f %8.2f %.0f\n", n, s, NR,
                    med / 1e3, p90 / 1e3, p99 / 1e3, max / 1e3, p99 / med, max / med, med
            }' "$dir/counts")
        med=${row##* }
        echo "${row% *}"
        if [ -z "$base" ]; then
            base=$med
        else
            awk -v a="$med" -v b="$base" -v n="$n" -v s="$s" \
                'BEGIN { printf "     N = %d: median at sigma = %s / first noise level: %.2f\n", n, s, a / b }'
        fi
    done
done
