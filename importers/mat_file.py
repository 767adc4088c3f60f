"""MATLAB ``.mat`` files: v4/v5/v7 through ``scipy.io.loadmat``, v7.3 (HDF5) through h5py.

Variables are flattened to raw channels: a vector ``ay`` -> ``ay``; a struct field
``chassis_accelerations.lateral``; an N x k matrix ``m`` -> ``m[0]`` .. ``m[k-1]`` (columns).
Character arrays, cells and anything non-numeric are listed but not readable as channels.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from importers.base import ChannelInfo, RawChannel, Reader, _Columns, tabular_channels, tabular_read
from replay.errors import SessionError

_MAX_COLUMNS = 64


def _add_array(cols: _Columns, name: str, arr: np.ndarray) -> None:
    if arr.dtype.kind not in "biuf":
        return
    arr = np.squeeze(arr)
    if arr.ndim == 0:
        return  # scalars (parameters) are not channels
    if arr.ndim == 1:
        cols.arrays[name] = arr
    elif arr.ndim == 2:
        # MATLAB stores signals as columns (N x k, N the longer side)
        if arr.shape[0] < arr.shape[1]:
            arr = arr.T
        if arr.shape[1] <= _MAX_COLUMNS:
            for j in range(arr.shape[1]):
                cols.arrays[f"{name}[{j}]"] = np.ascontiguousarray(arr[:, j])


def _walk_v5(cols: _Columns, name: str, obj: Any) -> None:
    from scipy.io.matlab import mat_struct

    if isinstance(obj, mat_struct):
        for f in obj._fieldnames:
            _walk_v5(cols, f"{name}.{f}", getattr(obj, f))
    elif isinstance(obj, np.ndarray) and obj.dtype.names:  # struct array loaded as record
        if obj.size == 1:
            rec = obj.reshape(-1)[0]
            for f in obj.dtype.names:
                _walk_v5(cols, f"{name}.{f}", rec[f])
    elif isinstance(obj, np.ndarray):
        _add_array(cols, name, obj)
    elif isinstance(obj, int | float) and not isinstance(obj, bool):
        return


def _walk_h5(cols: _Columns, name: str, obj: Any) -> None:
    import h5py

    if isinstance(obj, h5py.Group):
        for key in obj:
            if key.startswith("#"):
                continue  # '#refs#', '#subsystem#': MATLAB internals
            _walk_h5(cols, f"{name}.{key}" if name else key, obj[key])
    elif isinstance(obj, h5py.Dataset):
        cls = obj.attrs.get("MATLAB_class", b"")
        cls = cls.decode() if isinstance(cls, bytes) else str(cls)
        if cls in ("char", "cell", "function_handle") or obj.dtype.kind not in "biuf":
            return
        # v7.3 stores arrays transposed (column-major); _add_array orients N x k by size
        _add_array(cols, name, obj[()])


class MatReader(Reader):
    """Reader for MATLAB ``.mat`` files (v5 and v7.3)."""

    format = "mat"
    suffixes = (".mat",)
    tabular = True

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        super().__init__(path, time_source=time_source, recover=recover)
        self._cols: _Columns | None = None

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:
        return head.startswith(b"MATLAB")

    def _columns(self) -> _Columns:
        if self._cols is not None:
            return self._cols
        import h5py

        cols = _Columns()
        if h5py.is_hdf5(self.path):
            self.info["version"] = "7.3 (HDF5)"
            try:
                with h5py.File(self.path, "r") as fh:
                    _walk_h5(cols, "", fh)
            except Exception as exc:  # h5py raises OSError, KeyError, RuntimeError... on damage
                raise SessionError(
                    f"{self.path}: unreadable MAT v7.3 (HDF5) file: {type(exc).__name__}: {exc}"
                ) from None
        else:
            from scipy.io import loadmat

            try:
                data = loadmat(self.path, squeeze_me=True, struct_as_record=False)
            except Exception as exc:  # a damaged file: zlib.error, struct errors, ValueError...
                raise SessionError(
                    f"{self.path}: unreadable MAT file: {type(exc).__name__}: {exc}"
                ) from None
            self.info["version"] = "5"
            for key, val in data.items():
                if not key.startswith("__"):
                    _walk_v5(cols, key, val)
        if not cols.arrays:
            raise SessionError(f"{self.path}: the MAT file holds no numeric vectors")
        self._cols = cols
        return cols

    def channels(self) -> list[ChannelInfo]:
        return tabular_channels(self._columns())

    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        return tabular_read(self, self._columns(), names)
