"""The application layer: the ``uav-oa`` command line and the tools that join packages (the demo, benchmarks
across sim, models and the plugin). Nothing below imports it; ``gcs_plugin`` stays the flight-time plugin."""
