"""Learned models of uav-oa: depth estimation (:mod:`models.depth`) and the control networks (:mod:`models.control`)."""

__all__: list[str] = []
