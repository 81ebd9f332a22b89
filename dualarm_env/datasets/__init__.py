"""Demonstrations as datasets: Minari (demos) and LeRobot's v3.0 layout (lerobot)."""
