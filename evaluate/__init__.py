"""Experiment runner, plots, tables and benchmarks; run from a checkout: ``python -m evaluate``.

Installed under a private name, ``acslam_evaluate`` (``evaluate`` is also a popular PyPI
package, never shadowed): ``acslam-evaluate`` runs it from any directory. Its imports are
relative, so it runs under either name.
"""
