"""The evaluation table as people read it: markdown (the paper's layout, with how each policy flew), CSV, the bar
chart and the flown hallway paths (PNG). Pure renderings of :class:`models.evaluation.results.EvalSummary`."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np

from models.evaluation.paper import PAPER_TABLE, TEST_WORLDS
from models.evaluation.results import CIRCLE_REACH_M, EnergyShard, EvalSummary
from sim.world_io import load_world
from sim.worlds.catalog import world_path

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # after the Agg backend: no display on a ground station or CI


def markdown(result: EvalSummary) -> str:
    """The paper's table layout: rows policies, columns worlds, mean +- std (paper's figure)."""
    table = result.steps_until_collision
    worlds = sorted({w for row in table.values() for w in row})
    lines = ["| policy | " + " | ".join(worlds) + " | Wh/m (hallway) | wobbles |",
             "|---|" + "---|" * (len(worlds) + 2)]
    for policy, row in table.items():
        cells = []
        for w in worlds:
            r = row.get(w)
            if r is None:
                cells.append("")
                continue
            paper = PAPER_TABLE.get(policy)
            ref = f" ({paper[TEST_WORLDS.index(w)]})" if paper and w in TEST_WORLDS else ""
            trunc = f", {r.truncated} at {result.max_episode_steps}" if r.truncated else ""
            cells.append(f"{r.mean:.0f} +- {r.std:.0f}{ref}{trunc}")
        e = result.energy_wh_per_m.get(policy)
        wob = result.wobble_count.get(policy)
        cells.append("" if e is None else f"{e:.4f}")
        cells.append("" if wob is None else f"{wob:.1f}")
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + (f"\n\nMean +- std of steps until collision over {result.episodes} episodes per "
                               f"world ({result.depth} depth, seed {result.seed}); the paper's mean in parentheses.\n")
    if any(r.reach_m is not None for row in table.values() for r in row.values()):
        how = ["| policy | " + " | ".join(worlds) + " |", "|---|" + "---|" * len(worlds)]
        for policy, row in table.items():
            cells = []
            for w in worlds:
                c = row.get(w)
                if c is None or c.reach_m is None or c.distance_m is None or c.straight_fraction is None:
                    cells.append("")
                    continue
                circled = f", {c.circled} circled" if c.circled else ""
                cells.append(f"{c.distance_m:.0f} m, reach {c.reach_m:.1f} m, {100 * c.straight_fraction:.0f} % S"
                             f"{circled}")
            how.append(f"| {policy} | " + " | ".join(cells) + " |")
        text += ("\nHow they flew: mean path length per episode, mean reach (farthest from the start; a policy "
                 "circling on the spot stays under ~1.3 m), the share of \"go straight\" actions, and how many "
                 f"episodes circled (lasted {result.max_episode_steps} steps without getting "
                 f"{CIRCLE_REACH_M:g} m from the start).\n\n"
                 + "\n".join(how) + "\n")
    return text


def csv_text(result: EvalSummary) -> str:
    rows = ["policy,world,mean,std,episodes,truncated"]
    for policy, row in result.steps_until_collision.items():
        for world, r in row.items():
            rows.append(f"{policy},{world},{r.mean:.3f},{r.std:.3f},{r.episodes},{r.truncated}")
    return "\n".join(rows) + "\n"


def bar_chart(result: EvalSummary, path: Path) -> None:
    table = result.steps_until_collision
    policies = list(table)
    worlds = sorted({w for row in table.values() for w in row})
    fig, ax = plt.subplots(figsize=(10, 4.5), dpi=110)
    width = 0.8 / max(len(policies), 1)
    for k, p in enumerate(policies):
        cells = [table[p].get(w) for w in worlds]
        means = [math.nan if c is None else c.mean for c in cells]
        stds = [0.0 if c is None else c.std for c in cells]
        ax.bar(np.arange(len(worlds)) + k * width, means, width, yerr=stds, capsize=2, label=p)
    ax.set_xticks(np.arange(len(worlds)) + width * (len(policies) - 1) / 2, worlds)
    ax.set_ylabel("steps until collision")
    ax.legend(ncol=len(policies), fontsize=8)
    ax.set_title(f"Steps until collision ({result.depth} depth)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def energy_paths_png(energy: Sequence[EnergyShard], path: Path) -> None:
    """The flown paths in the energy hallway, one colour per policy."""
    world = load_world(world_path("Hallway"))
    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    for b in world.boxes:
        c, s = math.cos(math.radians(b.yaw_deg)), math.sin(math.radians(b.yaw_deg))
        hx, hy = b.size[0] / 2, b.size[1] / 2
        xs = [b.center[0] + c * u - s * v for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy))]
        ys = [b.center[1] + s * u + c * v for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy))]
        ax.fill(xs, ys, color="0.6")
    for k, en in enumerate(energy):
        for j, r in enumerate(en.runs):
            p = np.asarray(r.path)
            ax.plot(p[:, 0], p[:, 1], color=f"C{k}", lw=1.2, alpha=0.8, label=en.policy if j == 0 else None)
    if world.goal is not None:
        ax.plot(world.goal.x, world.goal.y, "*", color="gold", ms=16, label="goal")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("Energy hallway: flown paths")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
