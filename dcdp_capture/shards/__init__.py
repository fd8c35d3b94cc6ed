"""HDF5 dataset shards (docs/design.md, "Shards"): the schema, a writer, a reader and a torch Dataset.

The torch Dataset lives in :mod:`dcdp_capture.shards.dataset` so that reading shards does not
import torch.
"""

from .reader import ShardReader, checksum_problems, verify_shard
from .schema import KINDS, SCHEMA_VERSION, ShardError
from .writer import ShardWriter

__all__ = ["KINDS", "SCHEMA_VERSION", "ShardError", "ShardReader", "ShardWriter", "checksum_problems", "verify_shard"]
