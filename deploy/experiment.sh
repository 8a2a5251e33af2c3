#!/usr/bin/env bash
# The paper's comparison on one domain: every algo × seed as a run of its own, one after
# another, then one PNG per metric with a mean-and-band curve per algo and a Markdown table of
# final numbers.
#   deploy/experiment.sh CONFIG [--algos dtsil,ppo,ppo-exp,ppo-sil] [--seeds 5] [--steps N]
#                        [--optimum R] [--out DIR] [-- extra dtsil-run arguments]
# Runs go to DIR/ALGO-sSEED (default DIR: runs/experiment-<config>-<time>); a run folder that
# already has its summary.json is kept, so an interrupted experiment picks up where it stopped.
# Writes DIR/<metric>.png and DIR/results.md, and prints DIR.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
    sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
}

[[ $# -ge 1 && $1 != -* ]] || usage
config=$1
shift
[[ -f $config ]] || { echo "error: no config file $config (pass one of configs/*.toml)" >&2; exit 1; }
algos=dtsil,ppo,ppo-exp,ppo-sil
seeds=5
steps=
optimum=
out=
extra=()
while [[ $# -gt 0 ]]; do
    case $1 in
        --algos) algos=${2:?--algos needs a list}; shift 2 ;;
        --seeds) seeds=${2:?--seeds needs a number}; shift 2 ;;
        --steps) steps=${2:?--steps needs a number}; shift 2 ;;
        --optimum) optimum=${2:?--optimum needs a return}; shift 2 ;;
        --out) out=${2:?--out needs a folder}; shift 2 ;;
        --) shift; extra=("$@"); break ;;
        -h|--help) usage ;;
        *) echo "error: unknown option $1 (see deploy/experiment.sh --help)" >&2; exit 2 ;;
    esac
done
[[ $seeds =~ ^[1-9][0-9]*$ ]] || { echo "error: --seeds $seeds is not a positive number" >&2; exit 2; }
stem=$(basename "$config" .toml)
out=${out:-runs/experiment-$stem-$(date +%s)}
if [[ -z $optimum ]]; then
    # The config's satisfactory return is the optimum the paper reports for the domain.
    optimum=$(sed -n 's/^satisfactory_return *= *\([0-9_.]*\).*/\1/p' "$config" | tr -d _)
    [[ -n $optimum ]] || { echo "error: $config has no buffer.satisfactory_return: pass --optimum" >&2; exit 1; }
fi

cargo build --release --quiet --workspace --bins
# A Gymnasium config's actor needs the feature and the Python packages; built after the
# workspace, whose build would replace it with one without.
if grep -q '^name *= *"gymnasium"' "$config"; then
    DTSIL_GYMNASIUM_VENV="${DTSIL_GYMNASIUM_VENV:-$(deploy/fetch-gymnasium.sh)}"
    export DTSIL_GYMNASIUM_VENV
    cargo build --release --quiet -p actor --features gymnasium
fi
mkdir -p "$out"
IFS=, read -r -a algo_list <<< "$algos"
for algo in "${algo_list[@]}"; do
    for ((seed = 0; seed < seeds; seed++)); do
        dir=$out/$algo-s$seed
        if [[ -f $dir/summary.json ]]; then
            echo "$dir: done before, kept" >&2
            continue
        fi
        rm -rf "$dir"
        echo "== $algo, seed $seed" >&2
        target/release/dtsil-run --config "$config" --algo "$algo" --seed "$seed" \
            ${steps:+--steps "$steps"} --run-dir "$dir" "${extra[@]}" > /dev/null
    done
done

# The runs listed by name: a glob like ppo-s* would also take ppo-sil's runs.
metrics=() summaries=()
for algo in "${algo_list[@]}"; do
    m=() s=()
    for ((seed = 0; seed < seeds; seed++)); do
        m+=("$out/$algo-s$seed/metrics.jsonl")
        s+=("$out/$algo-s$seed/summary.json")
    done
    metrics+=("$algo=$(IFS=,; echo "${m[*]}")")
    summaries+=("$algo=$(IFS=,; echo "${s[*]}")")
done
target/release/dtsil-plot compare --out-dir "$out" \
    --metric avg_return_last40,best_return,distinct_embeddings "${metrics[@]}" > /dev/null
target/release/dtsil-plot table --optimum "$optimum" "${summaries[@]}" > "$out/results.md"
cat "$out/results.md" >&2
echo "$out"
