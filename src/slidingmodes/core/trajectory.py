"""The one result of every run: a time-major set of named, documented channels.

Every channel is a 1-D float array of length ``n`` (one value per recorded instant); vector
quantities are stored as scalar channels ``name_0 ... name_{k-1}`` and :meth:`Trajectory.stack`
returns them as an ``(n, k)`` array. Units are SI; each channel's unit and meaning are in
``specs``. Metrics and figures are pure functions of a trajectory.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UnknownNameError
from .types import ChannelSpec, FloatArray


class Trajectory(Mapping[str, FloatArray]):
    """Named channels of equal length, with units (see module docstring)."""

    def __init__(
        self,
        channels: Mapping[str, FloatArray],
        specs: Mapping[str, ChannelSpec] | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        lengths = {k: np.asarray(v).shape for k, v in channels.items()}
        n = {s[0] for s in lengths.values()}
        if len(n) > 1 or any(len(s) != 1 for s in lengths.values()):
            raise ValueError(f"channels must be 1-D of equal length, got {lengths}")
        self._ch = {k: np.asarray(v, dtype=float) for k, v in channels.items()}
        self.specs: dict[str, ChannelSpec] = dict(specs or {})
        self.meta: dict[str, Any] = dict(meta or {})

    def __getitem__(self, name: str) -> FloatArray:
        try:
            return self._ch[name]
        except KeyError:
            raise UnknownNameError("channel", name, self._ch) from None

    def __contains__(self, name: object) -> bool:  # not Mapping's: no error built per miss
        return name in self._ch

    def __iter__(self) -> Iterator[str]:
        return iter(self._ch)

    def __len__(self) -> int:
        return len(self._ch)

    @property
    def n(self) -> int:
        """Number of recorded instants."""
        return next(iter(self._ch.values())).shape[0] if self._ch else 0

    @property
    def t(self) -> FloatArray:
        return self._ch["t"]

    def stack(self, prefix: str) -> FloatArray:
        """Channels ``prefix_0 ... prefix_{k-1}`` as an (n, k) array."""
        pat = re.compile(re.escape(prefix) + r"_(\d+)$")
        idx = sorted((int(m.group(1)), k) for k in self._ch if (m := pat.match(k)))
        if not idx:
            raise UnknownNameError("channel prefix", prefix, self._ch)
        return np.column_stack([self._ch[k] for _, k in idx])

    def with_channels(
        self, extra: Mapping[str, FloatArray], specs: Mapping[str, ChannelSpec] | None = None
    ) -> Trajectory:
        ch = dict(self._ch)
        ch.update({k: np.asarray(v, dtype=float) for k, v in extra.items()})
        sp = dict(self.specs)
        sp.update(specs or {})
        return Trajectory(ch, sp, self.meta)

    def renamed(self, mapping: Mapping[str, str]) -> Trajectory:
        ch = {mapping.get(k, k): v for k, v in self._ch.items()}
        sp = {mapping.get(k, k): v for k, v in self.specs.items()}
        return Trajectory(ch, sp, self.meta)

    def select(self, mask: NDArray[np.bool_]) -> Trajectory:
        """The instants where ``mask`` is true."""
        return Trajectory({k: v[mask] for k, v in self._ch.items()}, self.specs, self.meta)

    # -- files ---------------------------------------------------------------------------
    def to_parquet(self, path: str | Path) -> None:
        """Write one column per channel (float64, SI units); units and meanings go in the
        schema metadata."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_arrays([_arrow(v) for v in self._ch.values()],
                                     names=list(self._ch))
        md = {
            "slidingmodes.specs": json.dumps(
                {k: [s.unit, s.description] for k, s in self.specs.items()}
            ),
            "slidingmodes.meta": json.dumps(self.meta, default=str),
        }
        table = table.replace_schema_metadata(md)
        pq.write_table(
            table,
            str(path),
            compression="zstd",
            use_dictionary=False,
            use_byte_stream_split=True,
        )

    @classmethod
    def from_parquet(cls, path: str | Path) -> Trajectory:
        import pyarrow.parquet as pq

        table = pq.read_table(str(path))
        md = table.schema.metadata or {}
        specs_raw = json.loads(md.get(b"slidingmodes.specs", b"{}"))
        meta = json.loads(md.get(b"slidingmodes.meta", b"{}"))
        specs = {k: ChannelSpec(u, d) for k, (u, d) in specs_raw.items()}
        ch = {name: table.column(name).to_numpy() for name in table.column_names}
        return cls(ch, specs, meta)


def _arrow(v: NDArray[Any]) -> Any:
    """A pyarrow array of a channel: float64 channels wrap their buffer (``pa.array`` would first
    import pandas to ask whether ``v`` is a pandas object, ~0.5 s of a run); others convert."""
    import pyarrow as pa

    if v.dtype == np.float64 and v.ndim == 1:
        c = np.ascontiguousarray(v)
        return pa.Array.from_buffers(pa.float64(), c.size, [None, pa.py_buffer(c)])
    return pa.array(v)
