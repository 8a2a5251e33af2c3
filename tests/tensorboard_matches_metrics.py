"""Reads a run folder's TensorBoard event files with TensorBoard's own reader and checks
that they hold every field of every metrics.jsonl line, at that line's env steps, once:
no scalar missing, none twice, none extra. Prints one line with the counts; exits 1 with
the first difference otherwise.

    python tensorboard_matches_metrics.py RUN_DIR
"""

import json
import math
import sys

from tensorboard.backend.event_processing import event_accumulator


def expected_scalars(metrics_path):
    """tag -> [(step, value)] in line order, as the learner writes them."""
    expected = {}
    lines = 0
    with open(metrics_path) as f:
        for line in f:
            if not line.strip():
                continue
            lines += 1
            m = json.loads(line)
            for tag, value in m.items():
                if value is None:
                    continue
                if isinstance(value, bool):
                    value = float(value)
                expected.setdefault(tag, []).append((m["env_steps"], float(value)))
    return expected, lines


def main(run_dir):
    expected, lines = expected_scalars(f"{run_dir}/metrics.jsonl")
    acc = event_accumulator.EventAccumulator(
        run_dir, size_guidance={event_accumulator.SCALARS: 0}
    )
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    if tags != set(expected):
        sys.exit(f"tags differ: only in TensorBoard {sorted(tags - set(expected))}, "
                 f"only in metrics.jsonl {sorted(set(expected) - tags)}")
    scalars = 0
    for tag, want in expected.items():
        got = [(e.step, e.value) for e in acc.Scalars(tag)]
        if len(got) != len(want):
            sys.exit(f"{tag}: {len(got)} scalars in TensorBoard, {len(want)} in metrics.jsonl")
        for i, ((gs, gv), (ws, wv)) in enumerate(zip(got, want)):
            # Simple values are f32: equal to the line's f64 within its rounding.
            if gs != ws or not math.isclose(gv, wv, rel_tol=1e-6, abs_tol=1e-30):
                sys.exit(f"{tag}, scalar {i}: TensorBoard has ({gs}, {gv}), "
                         f"metrics.jsonl ({ws}, {wv})")
        scalars += len(want)
    print(f"{lines} metrics lines, {len(tags)} tags, {scalars} scalars: all in TensorBoard once")


if __name__ == "__main__":
    main(sys.argv[1])
