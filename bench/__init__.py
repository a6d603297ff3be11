"""Benchmarks: ``python -m bench`` runs every ``bench/bench_*.py`` module's ``main()``.

Shared timing helpers live in :mod:`bench.common`.
"""
