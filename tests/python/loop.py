"""The reference for the Gymnasium domain's replays: a plain Python loop that makes the env
a config declares, resets it with the given seed, takes the given actions and prints, as one
JSON object, e_0 and each step's reward, terminated, truncated and e_t (the embedding
function's integers and the return so far, times return_scale, rounded).

    python loop.py '{"factory": "m:make" | "id": "...", "kwargs": {...}, "embedding": "m:f",
                     "python_path": [...], "seed": 0, "return_scale": 1, "actions": [...]}'
"""

import importlib
import json
import math
import sys


def function(name):
    module, attr = name.split(":")
    return getattr(importlib.import_module(module), attr)


def main():
    spec = json.loads(sys.argv[1])
    sys.path[:0] = spec.get("python_path", [])
    kwargs = spec.get("kwargs", {})
    if "id" in spec:
        import gymnasium

        env = gymnasium.make(spec["id"], **kwargs)
    else:
        env = function(spec["factory"])(**kwargs)
    embedding = function(spec["embedding"])
    scale = spec.get("return_scale", 1.0)
    total = 0.0

    def level(x):
        # Half away from zero, as Rust's f64::round (Python's round() goes to even).
        return int(math.copysign(math.floor(abs(x) + 0.5), x))

    def e(obs, info):
        return [int(v) for v in embedding(obs, info)] + [level(total * scale)]

    obs, info = env.reset(seed=spec["seed"])
    out = {"start": e(obs, info), "steps": []}
    for action in spec["actions"]:
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        out["steps"].append(
            {
                "reward": float(reward),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
                "embedding": e(obs, info),
            }
        )
        if terminated or truncated:
            break
    print(json.dumps(out))


main()
