"""numba options shared by the jitted functions of the engine that only compiled code calls: the
step kernel's parts (:mod:`.kernels`, :mod:`.step_parts`, :mod:`.laws`), the limits' blocks'
steps (:mod:`.limited`, :mod:`.limited_box`) and the world kernels' callees
(:mod:`.constrained_kernels`, :mod:`.multibody_kernels`, :mod:`.world_kernels`,
:mod:`.teleop_ticks`, :mod:`.couplings`).

:data:`CALLEE` is for a jitted function that only other compiled code calls, never Python: numba
then builds no CPython wrapper (the unboxing of each array argument and the boxing of the
result) and no C wrapper for it, code that its library would otherwise lower, optimize and turn
into machine code in every first run (the step kernel's libraries: 10 543 LLVM IR instructions
to optimize against 11 796 with the wrappers; docs/performance.md). Such a function raises a
TypeError when called from Python.
"""

from __future__ import annotations

from typing import Any

#: the options of a jitted function called only from compiled code (module docstring)
CALLEE: dict[str, Any] = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}
