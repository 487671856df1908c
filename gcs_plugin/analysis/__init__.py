"""Flight-bag analysis (``uav-oa analyze BAG...``): read any ROS 1 / ROS 2 bag, measure the flight, plot,
report, and replay its camera frames through a depth function and a controller.

Modules: :mod:`~gcs_plugin.analysis.reader` (open bags, find topics by type), :mod:`~.salvage`
(truncated or corrupt MCAP / ROS 1 files), :mod:`~.series` (topics -> time series), :mod:`~.metrics`,
:mod:`~.report`, :mod:`~.plots`, :mod:`~.replay`, :mod:`~.cli`.
"""

from gcs_plugin.analysis.errors import AnalysisError

__all__ = ["AnalysisError"]
