"""A corridor of `length` cells for the Gymnasium domain's tests.

Action 0 steps left, 1 right, 2 stays. The start cell is drawn from the reset's seed among
the first `starts` cells, so a seed names a layout; the right end pays 1 and ends the
episode, and the first visit of the cell before it pays 0.25 (a reward that is not a whole
number): 1.25 at most, from any start a short warm-up reaches.
`raise_at` makes a step at that cell raise (an env that fails mid-run). `embedding` is e_t;
the other functions are the wrong embeddings the tests give.
"""

import gymnasium
from gymnasium import spaces


class Corridor(gymnasium.Env):
    def __init__(self, length=8, starts=3, raise_at=None):
        self.length = length
        self.starts = starts
        self.raise_at = raise_at
        self.observation_space = spaces.Discrete(length)
        self.action_space = spaces.Discrete(3)
        self.cell = 0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = int(self.np_random.integers(self.starts))
        self.paid = False
        return self.cell, {"cell": self.cell}

    def step(self, action):
        if self.raise_at is not None and self.cell == self.raise_at:
            raise RuntimeError(f"the corridor broke at cell {self.cell}")
        move = {0: -1, 1: 1, 2: 0}[int(action)]
        self.cell = min(max(self.cell + move, 0), self.length - 1)
        at_end = self.cell == self.length - 1
        bonus = self.cell == self.length - 2 and not self.paid
        self.paid = self.paid or bonus
        reward = 1.0 if at_end else (0.25 if bonus else 0.0)
        return self.cell, reward, at_end, False, {"cell": self.cell}


def make(**kwargs):
    return Corridor(**kwargs)


def embedding(obs, info):
    return (int(obs),)


def a_list(obs, info):
    return [int(obs)]


def floats(obs, info):
    return (obs + 0.5,)


_calls = [0]


def growing(obs, info):
    """One integer more at each call: a length that changes after the reset."""
    _calls[0] += 1
    return tuple(range(_calls[0]))
