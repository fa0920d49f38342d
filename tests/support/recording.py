"""Reading a Rerun recording back, entity by entity, to check it against what it records."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader


class Recording:
    """An .rrd read back: per entity, its static components and its temporal rows sorted by ``step``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.static: dict[str, dict[str, pa.Array]] = defaultdict(dict)
        batches: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        for chunk in RrdReader(path).stream():
            batch = chunk.to_record_batch()
            if chunk.is_static:
                for name in batch.schema.names:
                    if name != "rerun.controls.RowId":
                        self.static[chunk.entity_path][name] = batch.column(name)
            else:
                batches[chunk.entity_path].append(batch)
        self.rows: dict[str, pa.Table] = {}
        for entity, parts in batches.items():  # Schema.equals, not a set: pyarrow 18 cannot hash a schema
            table = (
                pa.Table.from_batches(parts)
                if all(b.schema.equals(parts[0].schema, check_metadata=True) for b in parts)
                else pa.concat_tables([pa.Table.from_batches([b]) for b in parts], promote_options="default")
            )
            self.rows[entity] = table.sort_by("step") if "step" in table.column_names else table

    @property
    def entities(self) -> set[str]:
        return set(self.static) | set(self.rows)

    def times(self, entity: str, timeline: str) -> np.ndarray:
        return self.rows[entity].column(timeline).to_numpy()

    def lengths(self, entity: str, component: str) -> np.ndarray:
        """Instances per row."""
        col = self.rows[entity].column(component).combine_chunks()
        return col.value_lengths().to_numpy(zero_copy_only=False)

    def values(self, entity: str, component: str) -> np.ndarray:
        """Every instance of every row, concatenated in row order: (K,) or (K, 2)."""
        col = self.rows[entity].column(component).combine_chunks().flatten()
        while pa.types.is_list(col.type) or pa.types.is_large_list(col.type):  # line strips: lists of points
            col = col.flatten()
        if pa.types.is_fixed_size_list(col.type):
            return col.flatten().to_numpy().reshape(-1, col.type.list_size)
        return col.to_numpy(zero_copy_only=False)

    def static_value(self, entity: str, component: str) -> list:
        return self.static[entity][component].to_pylist()[0]
