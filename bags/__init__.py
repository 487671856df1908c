"""Reading ROS 1 and ROS 2 bags without a ROS installation, for every layer that needs recorded data.

Flight analysis (:mod:`gcs_plugin.analysis`) and the real RGB-D sources of the depth network
(:mod:`models.depth.real`) both read bags, so the reading lives below both and imports neither.

Modules: :mod:`~bags.reader` (open any bag, damaged ones included), :mod:`~bags.by_topic` (a bag whose
stored definitions AnyReader refuses), :mod:`~bags.salvage` (truncated or corrupt MCAP / ROS 1 files),
:mod:`~bags.kinds` (topics by message type), :mod:`~bags.images` (image messages as arrays),
:mod:`~bags.topics` (our recorder's topic names), :mod:`~bags.errors`. Nothing heavy is imported here,
so the light modules (kinds, topics, errors) stay cheap for a command line's ``--help``.
"""
