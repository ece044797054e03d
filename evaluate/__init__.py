"""Experiment runner, plots, tables and benchmarks; run from a checkout: ``python -m evaluate``.

Not installed into site-packages (``evaluate`` is also a popular PyPI package).
"""
