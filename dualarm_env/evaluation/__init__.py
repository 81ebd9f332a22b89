"""Measuring policies and the env: the benchmark (benchmark, episodes, report), smoothness metrics, robustness, statistics over seeds, videos, speed and constraint benchmarks."""
