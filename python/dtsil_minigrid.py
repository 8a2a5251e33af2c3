"""MiniGrid for dtsil-rs: the env with the facts its abstract state needs, and that state.

`make(env_id, **kwargs)` is `gymnasium.make(env_id, **kwargs)` wrapped so that each reset's
and step's `info` carries where the agent stands, which way it faces, what it carries and how
many doors are open: MiniGrid's observation is the agent's partial view, which says none of
these. `embedding(obs, info)` is DTSIL's e_t for it (the return so far is appended by
dtsil-rs): (x, y, direction, carrying, doors_open), with carrying 0 for nothing, else
MiniGrid's index of the object's type (key 5, ball 6, box 7).

Used from a config as
    factory = "dtsil_minigrid:make"
    embedding = "dtsil_minigrid:embedding"
    python_path = ["python"]
"""

import gymnasium
import minigrid  # noqa: F401  (registers the MiniGrid ids)
from minigrid.core.constants import OBJECT_TO_IDX
from minigrid.core.world_object import Door


class AgentInfo(gymnasium.Wrapper):
    """Adds the agent's cell, direction, load and the doors opened to `info`."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        grid = self.env.unwrapped.grid.grid
        # The doors of this layout, found once: scanning the grid every step would cost
        # more than the step itself.
        self._doors = [cell for cell in grid if isinstance(cell, Door)]
        return obs, self._add(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._add(info)

    def _add(self, info):
        env = self.env.unwrapped
        x, y = env.agent_pos
        carrying = env.carrying
        info = dict(info)
        info["agent"] = (
            int(x),
            int(y),
            int(env.agent_dir),
            0 if carrying is None else OBJECT_TO_IDX[carrying.type],
            sum(1 for door in self._doors if door.is_open),
        )
        return info


def make(env_id, **kwargs):
    return AgentInfo(gymnasium.make(env_id, **kwargs))


def embedding(obs, info):
    return info["agent"]
