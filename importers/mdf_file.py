"""ASAM MDF (v3/v4) measurement files through asammdf.

Each channel keeps its own group's master (time) channel, so channel groups of different rates
need no common time column. A name present in several groups is listed as ``name#<group>``
for every group but the first.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from importers.base import ChannelInfo, RawChannel, Reader
from replay.errors import SessionError


def _test_crash_hook(path: Path) -> None:
    """TEST ONLY: die by SIGSEGV on the file named by ``ASREPLAY_TEST_NATIVE_CRASH``.

    A one-byte-flipped MDF4 segfaulted inside asammdf (issue #15); no such file reproduces
    reliably with the pinned version, so the isolation tests make the reader die the way
    asammdf did. Unset (always, outside the tests) it does nothing.
    """
    name = os.environ.get("ASREPLAY_TEST_NATIVE_CRASH")
    if name and Path(path).name == name:
        os.kill(os.getpid(), signal.SIGSEGV)


class MdfReader(Reader):
    """Reader for ``.mf4``/``.mdf``/``.dat`` MDF files."""

    format = "mdf"
    suffixes = (".mf4", ".mdf", ".mf3")
    native_code = True  # asammdf's C extension segfaults on some damaged blocks

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        super().__init__(path, time_source=time_source, recover=recover)
        self._mdf: Any = None
        self._index: dict[str, tuple[int, int]] = {}
        self._listing: list[ChannelInfo] | None = None
        #: a CAN database decoding the file's raw CAN frames (``--dbc``)
        self.dbc: Path | None = None

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:
        return head.startswith(b"MDF     ") or head.startswith(b"UnFinMF")

    def _open(self) -> Any:
        if self._mdf is None:
            _test_crash_hook(self.path)
            from asammdf import MDF

            try:
                self._mdf = MDF(self.path)
            except Exception as exc:  # asammdf raises many types for damaged files
                msg = f"{self.path}: unreadable MDF file: {type(exc).__name__}: {exc}"
                # the half-built MDF object's __del__ fails (asammdf 8.8); collect it here,
                # silently, rather than at some later unrelated moment
                exc.__traceback__ = None
                del exc
                hook = sys.unraisablehook
                sys.unraisablehook = lambda _u: None
                try:
                    gc.collect()
                finally:
                    sys.unraisablehook = hook
                raise SessionError(msg) from None
            self.info["version"] = str(self._mdf.version)
            if self.dbc is not None:
                self._mdf = self._decode_can(self._mdf)
        return self._mdf

    def _decode_can(self, mdf: Any) -> Any:
        """The file's raw CAN frames decoded into signals with :attr:`dbc` (asammdf)."""
        assert self.dbc is not None
        if not self.dbc.is_file():
            raise SessionError(f"--dbc {self.dbc}: no such file")
        try:
            decoded = mdf.extract_bus_logging({"CAN": [(str(self.dbc), 0)]})
        except Exception as exc:  # canmatrix and asammdf raise many types for a bad DBC
            raise SessionError(
                f"{self.path}: cannot decode its CAN frames with {self.dbc}: "
                f"{type(exc).__name__}: {exc}"
            ) from None
        if not any(len(g.channels) > 1 for g in decoded.groups):
            raise SessionError(
                f"{self.path}: the DBC {self.dbc} decodes none of its CAN frames (no message "
                "ID of the database is in the log, or the log holds no raw CAN frames)"
            )
        self.info["dbc"] = str(self.dbc)
        return decoded

    def group_rates(self) -> dict[str, float]:
        """Sample rate [Hz] of every channel, from its group's time stamps (for inspect)."""
        mdf = self._open()
        self.channels()
        by_group: dict[int, float] = {}
        for gi, group in enumerate(mdf.groups):
            n = int(group.channel_group.cycles_nr)
            if n < 2:
                continue
            try:
                t = np.asarray(mdf.get_master(gi), dtype=np.float64)
            except Exception:  # an unreadable master: no rate shown, the import will say why
                continue
            if t.size > 1 and t[-1] > t[0]:
                by_group[gi] = (t.size - 1) / float(t[-1] - t[0])
        return {k: by_group[g] for k, (g, _) in self._index.items() if g in by_group}

    def channels(self) -> list[ChannelInfo]:
        if self._listing is not None:
            return self._listing
        mdf = self._open()
        masters = mdf.masters_db
        out: list[ChannelInfo] = []
        for gi, group in enumerate(mdf.groups):
            master = masters.get(gi)
            n = int(group.channel_group.cycles_nr)
            for ci, ch in enumerate(group.channels):
                if ci == master:
                    continue
                name = ch.name
                key = name if name not in self._index else f"{name}#{gi}"
                self._index[key] = (gi, ci)
                unit = getattr(ch, "unit", "") or None
                out.append(ChannelInfo(name=key, source=key, unit=unit, count=n))
        raw_can = [c for c in out if c.name.split("#")[0] == "CAN_DataFrame.ID"]
        if raw_can and self.dbc is None:
            self.warnings.append(
                f"raw CAN frames (CAN_DataFrame, {sum(c.count or 0 for c in raw_can)} frames "
                f"in {len(raw_can)} bus group(s)): their signals need a CAN database to "
                "decode: give it with --dbc FILE.dbc"
            )
        self._listing = out
        return out

    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        mdf = self._open()
        self.channels()
        out = {}
        for name in names:
            if name not in self._index:
                raise self._unknown(name)
            gi, ci = self._index[name]
            try:
                sig = mdf.get(group=gi, index=ci, raw=False)
            except Exception as exc:
                raise SessionError(f"{self.path}: channel {name!r} cannot be read: {exc}") from exc
            samples = np.asarray(sig.samples)
            if samples.dtype.kind not in "biuf":
                raise SessionError(
                    f"{self.path}: channel {name!r} is not numeric ({samples.dtype})"
                )
            out[name] = RawChannel(
                t=np.asarray(sig.timestamps, dtype=np.float64),
                values=samples.astype(np.float64),
                unit=sig.unit or None,
            )
        return out
