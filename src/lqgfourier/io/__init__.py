"""Files: atomic writes, streamed ``.npy``, data sets with JSON sidecars, modal telemetry
formats.
"""

from .atomic import (
    atomic_save_npy,
    atomic_write_json,
    atomic_write_text,
    read_json,
    remove_stale_temporaries,
)
from .dataset import (
    FORMAT_NAME,
    FORMAT_VERSION,
    load_dataset,
    save_dataset,
    sidecar_path,
    write_sidecar,
)
from .modes import load_modes
from .npy import NpyStreamWriter, file_sha256, load_npy, stream_npy

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "NpyStreamWriter",
    "atomic_save_npy",
    "atomic_write_json",
    "atomic_write_text",
    "file_sha256",
    "load_dataset",
    "load_modes",
    "load_npy",
    "read_json",
    "remove_stale_temporaries",
    "save_dataset",
    "sidecar_path",
    "stream_npy",
    "write_sidecar",
]
