"""Simulated world for software-in-the-loop: scene, dynamics, cameras, worlds and the gym env."""
