#!/usr/bin/env bash
# Soak benchmark: the whole system (dtsil-run: buffer service, learner, actors) on
# Key-Door-Treasure for a long time, with the resident memory (VmRSS) of every process and
# the buffer's size sampled once a minute.
#   deploy/soak.sh [--minutes N] [--out DIR] [-- DTSIL-RUN ARGS...]
# Writes DIR/memory.jsonl (one line per sample) and DIR/soak.md (the series as a table);
# the run itself is in DIR/run. Defaults: 30 minutes, runs/soak-<time>.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=30
out="runs/soak-$(date +%s)"
while [[ $# -gt 0 ]]; do
    case "$1" in
        --minutes) minutes="$2"; shift 2 ;;
        --out) out="$2"; shift 2 ;;
        --) shift; break ;;
        *) echo "error: unknown argument $1 (see the comment at the top of $0)" >&2; exit 2 ;;
    esac
done
cargo build --release --quiet --workspace --bins
mkdir -p "$out"
run="soak-$$-$(date +%s)"
# No step budget and no target: the run goes on until the soak ends it.
target/release/dtsil-run --config configs/key_door_treasure.toml --run "$run" \
    --run-dir "$out/run" --steps 1000000000000 --set run.stop_avg_return=1e9 "$@" \
    >"$out/dtsil-run.out" 2>"$out/dtsil-run.err" &
supervisor=$!
trap 'kill -INT $supervisor 2>/dev/null || true' EXIT

# Resident memory in MiB of the process whose command line matches $1, or "null".
rss_of() {
    local pid
    pid=$(pgrep -f -- "$1" | head -n 1 || true)
    if [[ -n "$pid" && -r /proc/$pid/status ]]; then
        awk '/^VmRSS:/ { printf "%.1f", $2 / 1024 }' "/proc/$pid/status"
    else
        echo null
    fi
}

: >"$out/memory.jsonl"
start=$(date +%s)
for ((minute = 0; minute <= minutes; minute++)); do
    sleep $((start + 60 * minute - $(date +%s) > 0 ? start + 60 * minute - $(date +%s) : 0))
    kill -0 "$supervisor" 2>/dev/null || { echo "error: the run stopped early (see $out/dtsil-run.err)" >&2; exit 1; }
    stats=$(target/release/dtsil-probe --run "$run" --json stats 2>/dev/null || echo null)
    printf '{"minute":%d,"supervisor_mib":%s,"buffer_mib":%s,"learner_mib":%s,"actor0_mib":%s,"actor1_mib":%s,"stats":%s}\n' \
        "$minute" "$(rss_of "dtsil-run --config configs/key_door_treasure.toml --run $run ")" \
        "$(rss_of "dtsil-buffer serve --run $run ")" "$(rss_of "dtsil-learner --run $run ")" \
        "$(rss_of "dtsil-actor run --run $run .*--actor-id 0 ")" \
        "$(rss_of "dtsil-actor run --run $run .*--actor-id 1 ")" "$stats" >>"$out/memory.jsonl"
done
kill -INT "$supervisor"
wait "$supervisor" || true
trap - EXIT

python3 - "$out" <<'EOF'
import json, sys
out = sys.argv[1]
rows = [json.loads(l) for l in open(f"{out}/memory.jsonl")]
lines = ["| minute | env steps | episodes | entries | bytes held (KiB) | supervisor | buffer | learner | actor 0 | actor 1 |",
         "|---|---|---|---|---|---|---|---|---|---|"]
for r in rows:
    s = r["stats"] or {}
    lines.append("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |".format(
        r["minute"], s.get("steps", "-"), s.get("episodes", "-"), s.get("entries", "-"),
        round(s.get("bytes_held", 0) / 1024) if s else "-",
        *(r[k] for k in ["supervisor_mib", "buffer_mib", "learner_mib", "actor0_mib", "actor1_mib"])))
text = "Resident memory (MiB) of each process, sampled once a minute.\n\n" + "\n".join(lines) + "\n"
open(f"{out}/soak.md", "w").write(text)
print(text)
EOF
