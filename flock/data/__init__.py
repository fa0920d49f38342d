"""flock datasets: MCAP shards with a versioned schema, their writer, reader, checker, loader and export.

:mod:`flock.data.dataset` holds the format; :mod:`flock.data.outcomes` recomputes
every action's outcome from the stored worlds.
"""
