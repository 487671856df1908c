"""The paper's evaluation: steps until collision in Env-1..6, energy in the hallway, attention."""
