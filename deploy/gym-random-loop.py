"""The reference for the Gymnasium domain's speed: a plain Python loop stepping a config's
env with uniformly random actions, as fast as one core steps it.

    python gym-random-loop.py CONFIG [SECONDS]

Prints two figures: steps/s of the env as the config makes it, with its embedding function
called after each step (what an actor calls per step), and of the bare env (the factory's
or gymnasium.make's env without the embedding). Run by the venv's python
(deploy/fetch-gymnasium.sh), from the repository root.
"""

import importlib
import random
import sys
import time
import tomllib


def function(name):
    module, attr = name.split(":")
    return getattr(importlib.import_module(module), attr)


def make(spec):
    kwargs = spec.get("kwargs", {})
    if "id" in spec:
        import gymnasium

        return gymnasium.make(spec["id"], **kwargs)
    return function(spec["factory"])(**kwargs)


def steps_per_s(env, embed, seconds, seed):
    rng = random.Random(0)
    n = env.action_space.n
    obs, info = env.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        obs, reward, terminated, truncated, info = env.step(rng.randrange(n))
        if embed is not None:
            embed(obs, info)
        steps += 1
        if terminated or truncated:
            obs, info = env.reset(seed=seed)
    return steps / (time.perf_counter() - start)


def main():
    config = tomllib.load(open(sys.argv[1], "rb"))
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
    spec = config["env"]["gymnasium"]
    sys.path[:0] = spec.get("python_path", [])
    seed = spec.get("layout_seed", 0)
    env = make(spec)
    with_embedding = steps_per_s(env, function(spec["embedding"]), seconds, seed)
    bare = env.unwrapped if hasattr(env, "unwrapped") else env
    alone = steps_per_s(bare, None, seconds, seed)
    print(f"python loop, random actions, 1 core: {with_embedding:.0f} steps/s with the embedding "
          f"function, {alone:.0f} steps/s for the bare env")


main()
