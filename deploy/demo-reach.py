#!/usr/bin/env python3
"""How well a run's agent follows its demonstrations: over the last N episodes that followed
one, grouped by the last component of the target embedding (the total so far on the grid
domains and the mazes), the mean imitation success u/|g| and the share of episodes whose
trajectory reached the target embedding itself.

    deploy/demo-reach.py RUN_DIR [N]      (N default 1500; needs dtsil-buffer next to
                                           dtsil-run in target/release, or DTSIL_BIN)
"""
import collections
import json
import os
import subprocess
import sys


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__.strip())
    run_dir, last = sys.argv[1], int(sys.argv[2]) if len(sys.argv) == 3 else 1500
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    binary = os.path.join(os.environ.get("DTSIL_BIN", os.path.join(root, "target", "release")), "dtsil-buffer")
    dump = subprocess.run([binary, "dump", os.path.join(run_dir, "buffer")],
                          capture_output=True, text=True)
    if dump.returncode != 0:
        sys.exit(f"error: {binary} dump failed: {dump.stderr.strip()}")
    followed = []
    for line in dump.stdout.splitlines():
        episode = json.loads(line)
        header = episode["header"]
        target = header["demo_target"]
        if target is not None:
            followed.append((target[-1], header["imitation_success"], target in episode["embeddings"]))
    followed = followed[-last:]
    groups = collections.defaultdict(list)
    for total, success, reached in followed:
        groups[total].append((success, reached))
    print(f"{len(followed)} episodes that followed a demonstration")
    print("target total  episodes  mean success  target reached")
    for total, rows in sorted(groups.items()):
        n = len(rows)
        print(f"{total:>12}  {n:>8}  {sum(r[0] for r in rows) / n:>12.2f}  {sum(r[1] for r in rows) / n:>14.2f}")


if __name__ == "__main__":
    main()
