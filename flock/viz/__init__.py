"""Rerun recordings of rollouts and curves (:mod:`.recorder`), the recorder process, and the viewer.

:mod:`.recorder` writes the file; :mod:`.entities`, :mod:`.columns`, :mod:`.blueprint` and
:mod:`.style` build what goes into it. Importing this package loads nothing heavy; rerun is
imported by those modules.
"""
