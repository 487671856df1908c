"""Shipped world files (``<Name>.toml``) and the catalog that makes them (:mod:`sim.worlds.catalog`)."""
