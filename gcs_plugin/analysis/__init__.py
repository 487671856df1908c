"""Flight-bag analysis (``uav-oa analyze BAG...``): measure the flight, plot, report, and replay its camera
frames through a depth function and a controller.

Bags are read by :mod:`bags` (any ROS 1 / ROS 2 bag, salvage of damaged ones, topics by type);
:mod:`~gcs_plugin.analysis.reader` re-exports it under the names analysis has used. Modules:
:mod:`~.series` (topics -> time series), :mod:`~.metrics`, :mod:`~.report`, :mod:`~.plots`,
:mod:`~.replay`, :mod:`~.cli`.
"""

from gcs_plugin.analysis.errors import AnalysisError

__all__ = ["AnalysisError"]
