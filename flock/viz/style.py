"""What a flock recording is made of, by name: its timelines, series, arrows, colours and sizes.

Colours follow the paper's Figure 1 (boids black, the agent red, its inner radius red, its
outer radius green, the world border red); :mod:`flock.viz.recorder` describes the entities.
"""

from __future__ import annotations

import numpy as np

APPLICATION_ID = "flock"
STEP, EPISODE, EPISODE_STEP, TRAIN_STEP = "step", "episode", "episode_step", "train_step"
#: The series of ``metrics``, in order: four values a frame.
SERIES = ("reward", "eps_f", "eps_g", "neighbours")
#: The agent's arrows, in order: all three on every frame but the last, which has the velocity only.
AGENT_ARROWS = ("velocity", "action", "a*")
#: Points in the agent's trail (None: its whole path since the episode began).
DEFAULT_TRAIL = 10
#: Arrows are drawn this many times their length, so that a unit velocity shows in a 50-unit world.
DEFAULT_ARROW_SCALE = 3.0
BOID_RADIUS = 0.5
AGENT_RADIUS = 0.6
LEARNER_RADIUS = 0.75  # over the agent's and the boids' points: every learner shows in its colour

BLACK = (0, 0, 0)
RED = (220, 20, 20)
GREEN = (0, 160, 0)
GREY = (110, 110, 110)
ACTION_COLOR = (30, 90, 230)  # blue: the action taken
EXPERT_COLOR = (255, 150, 0)  # orange: a*
PURPLE = (150, 60, 200)
TRAIL_COLOR = (220, 20, 20, 110)  # the agent's red, translucent
MARK_COLOR = (255, 0, 200, 120)  # magenta, translucent: a marked state (the learner's action is not a*'s)
MARK_RADIUS = 1.2  # around the agent's point
SERIES_COLORS = ((225, 225, 225), ACTION_COLOR, EXPERT_COLOR, GREEN)  # plots have a dark background


def learner_colors(k: int) -> np.ndarray:
    """One colour a learner (k, 3) uint8, from matplotlib's qualitative maps, learner 0 red as the agent."""
    from matplotlib import colormaps

    table = colormaps["tab10" if k <= 10 else "tab20"].colors
    order = [(3 + i) % len(table) for i in range(k)]  # tab10's red first
    return (np.asarray([table[j] for j in order]) * 255).round().astype(np.uint8)
