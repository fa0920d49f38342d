"""Rerun recordings of rollouts and curves (:mod:`.recorder`), the recorder process, and the viewer.

Importing this package loads nothing heavy; rerun is imported by :mod:`flock.viz.recorder`.
"""
