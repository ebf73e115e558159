"""Benchmarks (`make bench`). Each ``bench_<section>.py`` exposes ``run() -> list[Row]``."""
