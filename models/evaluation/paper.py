"""The paper's evaluation as published (Singla, Padakandla, Bhatnagar): its policies, its six test worlds and its
table of mean steps until collision, which every evaluation table prints beside ours."""

from __future__ import annotations

BASELINES = ("straight", "random")
"""Policies without weights."""
POLICIES = (*BASELINES, "dqn", "d3qn", "drqn", "darqn")
TEST_WORLDS = ("Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6")
PAPER_TABLE: dict[str, tuple[int, ...]] = {
    "straight": (61, 58, 76, 65, 42, 27),
    "random": (125, 176, 113, 162, 121, 42),
    "dqn": (207, 229, 286, 634, 384, 162),
    "d3qn": (248, 271, 297, 658, 414, 177),
    "darqn": (323, 342, 326, 764, 652, 247),
}
"""Mean steps until collision in the paper's Table (DRQN is not in it)."""
