"""The ground-station plugin and the ``uav-oa`` command line."""
