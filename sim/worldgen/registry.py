"""The layouts by name: :func:`generate` makes a world from a generator's name, a seed and keyword parameters."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any, Generic, TypeVar

from sim.scene import World
from sim.worldgen.cafe import cafe
from sim.worldgen.hallways import hallway, turns_hallway
from sim.worldgen.maze import maze
from sim.worldgen.params import (
    CafeParams,
    HallwayParams,
    LayoutParams,
    MazeParams,
    PolesParams,
    RoomParams,
    TurnsHallwayParams,
)
from sim.worldgen.rooms import poles, room

P = TypeVar("P", bound=LayoutParams)


@dataclass(frozen=True)
class Generator(Generic[P]):
    """One named layout: the dataclass of its keyword parameters and the function that lays it out."""

    params: type[P]
    layout: Callable[[int, P], World]


GENERATORS: dict[str, Generator[Any]] = {
    "hallway": Generator(HallwayParams, hallway),
    "turns_hallway": Generator(TurnsHallwayParams, turns_hallway),
    "room": Generator(RoomParams, room),
    "maze": Generator(MazeParams, maze),
    "poles": Generator(PolesParams, poles),
    "cafe": Generator(CafeParams, cafe),
}
"""Every generator by name."""


def generator_parameters(name: str) -> tuple[str, ...]:
    """The keyword parameters of generator ``name``."""
    return tuple(f.name for f in fields(_lookup(name).params))


def _lookup(name: str) -> Generator[Any]:
    if name not in GENERATORS:
        raise ValueError(f"unknown generator {name!r}; known: {', '.join(GENERATORS)}")
    return GENERATORS[name]


def generate(name: str, seed: int, **params: Any) -> World:
    """The world made by generator ``name`` from ``seed`` and ``params``.

    Raises:
        ValueError: unknown generator, unknown parameter (the message names it and lists the
            known ones), a negative seed or a parameter value out of range.
    """
    gen = _lookup(name)
    known = generator_parameters(name)
    for key in params:
        if key not in known:
            raise ValueError(f"generator {name!r} has no parameter {key!r}; parameters: {', '.join(known)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return gen.layout(seed, gen.params(**params))


def with_name(world: World, name: str) -> World:
    """The same world under another name."""
    return replace(world, name=name)
