"""flock datasets: MCAP shards with a versioned schema, their writer, reader, checker, loader and export.

:mod:`flock.data.dataset` gathers the format's public names (the format is described
there); they live in :mod:`~flock.data.schema` (the versioned schema and field
table), :mod:`~flock.data.codec` (the protobuf wire codec), :mod:`~flock.data.writer`,
:mod:`~flock.data.reader`, :mod:`~flock.data.loader` (transitions and stored
episodes, what the learners use), :mod:`~flock.data.check`, :mod:`~flock.data.summary`
and :mod:`~flock.data.export`. :mod:`flock.data.outcomes` recomputes every action's
outcome from the stored worlds.
"""
