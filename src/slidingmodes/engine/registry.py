"""How a class enters the compiled engine: per-family registries of encoders.

Each supported class contributes its own encoding, registered next to its family's others in an
``encode_*`` module of the engine::

    @LAWS.encodes(Linear, check=gains_fit(lambda law: (law.D,)))
    def _linear(law: Linear, enc: Encoding, k: int) -> tuple[int, int]:
        return LAW_LINEAR, enc.floats(np.broadcast_to(law.D, (k,)))

A registry looks a part up by its *exact* type (a subclass may override behaviour, so it stays
on the reference step) and answers two questions: :meth:`Registry.reason` -- why a part is not
compiled (None: it is), and :meth:`Registry.encode` -- write the part into the program under
construction (:class:`Encoding`, the tables of :mod:`.layout`). Nothing here imports numba.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from . import layout as K

if TYPE_CHECKING:
    from ..control.controller import SlidingModeController

F = TypeVar("F", bound=Callable[..., Any])
Check = Callable[..., "str | None"]


class Registry:
    """The encoders of one family of parts (``what``: e.g. "reaching law")."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._encode: dict[type, Callable[..., Any]] = {}
        self._check: dict[type, Check] = {}

    def encodes(self, *classes: type, check: Check | None = None) -> Callable[[F], F]:
        """Register the decorated function as the encoder of ``classes`` (exact types), with an
        optional ``check(part, path, controller, *args) -> reason | None``."""

        def register(fn: F) -> F:
            for cls in classes:
                self._encode[cls] = fn
                if check is not None:
                    self._check[cls] = check
            return fn

        return register

    def names(self) -> list[str]:
        """The supported classes' names."""
        return sorted(c.__name__ for c in self._encode)

    def reason(self, part: Any, path: str, controller: SlidingModeController,
               *args: Any) -> str | None:
        """Why ``part`` is not compiled (None: it is)."""
        cls = type(part)
        if cls not in self._encode:
            return f"{path}: {self.what} {cls.__name__}"
        check = self._check.get(cls)
        return None if check is None else check(part, path, controller, *args)

    def encode(self, part: Any, enc: Encoding, *args: Any) -> Any:
        """Write ``part`` into the program (the encoder's own return value)."""
        return self._encode[type(part)](part, enc, *args)


REFERENCES = Registry("reference")
TASKS = Registry("task map")
MANIFOLDS = Registry("manifold")
LAWS = Registry("reaching law")
ESTIMATORS = Registry("estimator")
ACTUATIONS = Registry("actuation")
SATURATIONS = Registry("saturation")
MODELS = Registry("model")
#: the controller class itself (a LimitedController encodes its limits and torque box)
CONTROLLERS = Registry("controller")


def gains_fit(gains: Callable[[Any], Sequence[NDArray[Any]]]) -> Check:
    """A check that every gain array of a law has 1 or k components (k: the level's dim)."""

    def check(part: Any, path: str, controller: Any, k: int) -> str | None:
        sizes = [np.asarray(g).size for g in gains(part)]
        if any(s not in (1, k) for s in sizes):
            return f"{path}: gains of size {sizes} for a level of dimension {k}"
        return None

    return check


class Encoding:
    """The program under construction: int and float lists (each ``add`` returns its offset),
    the channel slots in the reference's insertion order, the frame rows and the task and
    reference-term tables. ``controller``: the controller being encoded; ``nv``: its model's."""

    def __init__(self, controller: SlidingModeController) -> None:
        self.controller = controller
        self.nv = int(controller.nv)
        self.i: list[int] = [0] * K.H_SIZE_ALL
        self.f: list[float] = [0.0] * K.F_SIZE
        self.keys: dict[str, int] = {}
        self.frames: dict[int, int] = {}
        self.task_rows: list[list[int]] = []
        self.task_names: list[tuple[str, ...]] = []
        self.term_rows: list[list[int]] = []
        self.force_signal: str | None = None
        self.force_size = 0
        self.scalars: list[str] = []

    # ---- buffers ------------------------------------------------------------------------------
    def floats(self, values: Any) -> int:
        off = len(self.f)
        self.f.extend(float(x) for x in np.asarray(values, dtype=float).ravel())
        return off

    def zeros(self, n: int) -> int:
        off = len(self.f)
        self.f.extend([0.0] * int(n))
        return off

    def ints(self, values: Sequence[int] | NDArray[Any]) -> int:
        off = len(self.i)
        self.i.extend(int(x) for x in values)
        return off

    def table(self, rows: list[list[int]]) -> int:
        return self.ints([x for r in rows for x in r]) if rows else len(self.i)

    # ---- shared tables ----------------------------------------------------------------------
    def slot(self, key: str) -> int:
        """The channel slot of ``key`` (a key written twice keeps its first place)."""
        if key not in self.keys:
            self.keys[key] = len(self.keys)
        return self.keys[key]

    def slots(self, keys: Sequence[str]) -> int:
        """iw offset of the slots of ``keys``."""
        return self.ints([self.slot(k) for k in keys])

    def frame_row(self, fid: int) -> int:
        return self.frames.setdefault(fid, len(self.frames))

    def reference(self, ref: Any) -> tuple[int, int]:
        """The reference's terms appended to the term table: (first row, count)."""
        rows: list[list[int]] = REFERENCES.encode(ref, self)
        start = len(self.term_rows)
        self.term_rows.extend(rows)
        return start, len(rows)

    def task(self, task: Any) -> int:
        """The task map's row in the task table."""
        row, names = TASKS.encode(task, self)
        self.task_rows.append(row)
        self.task_names.append(names)
        return len(self.task_rows) - 1

    def scalar(self, signal: str) -> int:
        """The index j of a scalar signal a manifold reads (the loop passes its value and
        presence as ``F[2 j]``, ``F[2 j + 1]``; :mod:`.couplings`)."""
        if signal not in self.scalars:
            self.scalars.append(signal)
        return self.scalars.index(signal)

    def reads_force(self, signal: str, size: int) -> None:
        """A manifold reads the force signal ``signal`` of ``size`` components."""
        self.force_signal = signal
        self.force_size = size
