"""agents: controllers for the smahc flutter-suppression environment (baselines, RL)."""
