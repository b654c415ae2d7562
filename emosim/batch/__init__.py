"""Batch evaluation and sweeps: many items on a local process pool or a Ray cluster, resumable.

`run_batch` runs items (`BatchItem`: a name, a key hashing input and config, a payload)
through an item function on a backend and writes one table; `emosim.batch.pipeline` is the
evaluation item (retarget -> track -> plausibility report), `emosim.batch.sweep` the
case-study sweeps.
"""

from emosim.batch.backends import BACKENDS, init_ray, run_item
from emosim.batch.items import BatchItem, folder_items, generation_items, item_key, read_spec
from emosim.batch.pipeline import PipelineConfig, evaluate_item
from emosim.batch.runner import BatchResult, item_path, read_record, run_batch
from emosim.batch.table import read_parquet_rows, write_table

__all__ = ["BACKENDS", "BatchItem", "BatchResult", "PipelineConfig", "evaluate_item", "folder_items",
           "generation_items", "init_ray", "item_key", "item_path", "read_parquet_rows", "read_record", "read_spec",
           "run_batch", "run_item", "write_table"]
