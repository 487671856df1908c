"""Gymnasium ids: ``UavOA/<World>-v0`` for every shipped world and ``UavOA/World-v0`` for any file."""

from __future__ import annotations

import gymnasium

from sim.worlds.catalog import CATALOG

ENTRY_POINT = "sim.env:UavOAEnv"
NAMESPACE = "UavOA"


def env_id(world_name: str) -> str:
    """The registered id of a shipped world, e.g. ``Env-1`` -> ``UavOA/Env-1-v0``."""
    return f"{NAMESPACE}/{world_name}-v0"


def register_envs() -> list[str]:
    """Register every id once (idempotent); returns the ids of the shipped worlds."""
    ids = []
    for name in CATALOG:
        eid = env_id(name)
        ids.append(eid)
        if eid not in gymnasium.registry:
            gymnasium.register(id=eid, entry_point=ENTRY_POINT, kwargs={"world": name})
    generic = env_id("World")
    if generic not in gymnasium.registry:
        gymnasium.register(id=generic, entry_point=ENTRY_POINT)
    return ids
