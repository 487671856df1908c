"""Co-simulation: a real autopilot (PX4 SITL with SIH physics) flies our worlds.

``uav-oa cosim`` runs no dynamics of its own. It follows the autopilot's pose from its ground-station
link (:mod:`sim.cosim.follower`), maps PX4's local frame onto the world at arming
(:mod:`sim.cosim.alignment`), renders and streams the camera from that pose with the SITL's camera
service, and detects collisions with the world (:mod:`sim.cosim.run`).
"""
