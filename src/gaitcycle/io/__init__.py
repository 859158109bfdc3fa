"""Results as files: branches (CSV/Parquet) and basins (Zarr). The outer ring: the engine
returns data and never imports this package."""

from .branch import branch_to_frame, load_branch, save_branch, save_branch_meta, sidecar_path
from .meta import provenance

__all__ = ["branch_to_frame", "load_branch", "provenance", "save_branch", "save_branch_meta", "sidecar_path"]
