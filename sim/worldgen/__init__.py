"""Named world generators: a :class:`sim.scene.World` from a seed and a few parameters.

``generate(name, seed, **params)`` calls one of the generators in :data:`GENERATORS`:

* ``hallway`` -- a straight hallway, wide or narrow, closed at both ends, optionally with
  pilasters and a few obstacles against its walls.
* ``turns_hallway`` -- the energy hallway: straight with two 45-degree turns, a goal after the
  second, the spawn at the beginning facing along it.
* ``room`` -- an enclosed area with scattered static obstacles of varied size and shape (crates,
  cabinets, pillars, poles, columns, plants) and horizontal structures (tables, high tables,
  signboards, shelves, ceiling-fan discs) that cut through the flight band.
* ``maze`` -- a maze of narrow pathways (1.5-2.5 m) and no scattered obstacles.
* ``poles`` -- a small enclosed area with poles (and a few square pillars).
* ``cafe`` -- a cafe: tables with chair-like boxes, high tables with stools, a counter, plants,
  fans, and walking people (:class:`sim.scene.Human`).

Conventions. The floor is z = 0 and the ceiling is at 2.8-3.5 m. Every world is enclosed by walls
(hallways are closed at their ends), so a straight flight always ends at an obstacle. The drone
flies at 1.2 m, in the band 0.9-1.5 m (:data:`sim.worldgen.clearance.FLIGHT_BAND`); horizontal
structures (:data:`sim.worldgen.furniture.HORIZONTAL_KINDS`) have a part in that band. No primitive,
and no person's start, lies within :data:`~sim.worldgen.clearance.SPAWN_CLEARANCE_M` of any point of
the spawn region at any height in the band (checked before a world is returned).

Determinism. Every random number comes from :class:`sim.worldgen.rng.Rng`, and every coordinate is
rounded (to 1 mm, angles to 0.01 deg, colours to 0.001), so the same seed and parameters give the
same world on any machine. Layout and appearance use separate streams: changing ``texture_set`` or
``lighting`` keeps the layout.

The modules, one job each:

* :mod:`~sim.worldgen.registry` -- the generators by name, :func:`generate`;
* :mod:`~sim.worldgen.params` -- every layout's parameters, one dataclass per layout;
* :mod:`~sim.worldgen.hallways`, :mod:`~sim.worldgen.rooms` (room, poles), :mod:`~sim.worldgen.maze`,
  :mod:`~sim.worldgen.cafe` -- the layouts;
* :mod:`~sim.worldgen.furniture` -- obstacles in their own frame;
* :mod:`~sim.worldgen.placement` -- footprints, scattering, spawn regions;
* :mod:`~sim.worldgen.building` -- placed primitives, walls, the finished world;
* :mod:`~sim.worldgen.clearance` -- distances to obstacles, the spawn check;
* :mod:`~sim.worldgen.looks` -- materials, floors, ceilings, lighting;
* :mod:`~sim.worldgen.rng` -- the version-stable random stream and rounding.
"""

from sim.worldgen.registry import GENERATORS, Generator, generate, generator_parameters, with_name

__all__ = ["GENERATORS", "Generator", "generate", "generator_parameters", "with_name"]
