"""The share of a run's last episodes that earned a reward: for sparse-reward tasks whose
only reward is success (MiniGrid), the success rate of what the agents did at the end.

    python3 deploy/success-rate.py [--last N] RUN_DIR ...

Reads each run's episode log through `target/release/dtsil-buffer dump` (all envs, in the
order the buffer took them) and prints one line per run.
"""

import argparse
import json
import subprocess


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--last", type=int, default=200)
    parser.add_argument("runs", nargs="+")
    args = parser.parse_args()
    for run in args.runs:
        dump = subprocess.run(
            ["target/release/dtsil-buffer", "dump", f"{run}/buffer"],
            capture_output=True, text=True, check=True,
        ).stdout.splitlines()
        last = [json.loads(line) for line in dump][-args.last:]
        won = sum(1 for episode in last if sum(episode["rewards"]) > 0)
        print(f"{run}: {won} of the last {len(last)} episodes earned a reward ({won / len(last):.2f})")


main()
