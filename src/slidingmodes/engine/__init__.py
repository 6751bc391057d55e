"""The one compiled engine: everything numba compiles, chosen where a run is assembled.

* :mod:`.layout` -- the one layout of the program tables and the codes of every part;
* :mod:`.registry` and the ``encode_*`` modules -- each supported class's encoding
  (``@LAWS.encodes(Linear)`` ...); :mod:`.program` -- the builder walking a controller;
* :mod:`.kernels` (with :mod:`.manifolds`, :mod:`.laws`, :mod:`.kinematics`, :mod:`.hierarchy`,
  :mod:`.linalg`, :mod:`.memory`) -- the one controller-step kernel;
* :mod:`.step` -- the rigid-body step around Pinocchio's Data; :mod:`.loop` /
  :mod:`.loop_kernels` -- the 1-DOF closed loop (plant RK4, sensors, the same step kernel);
* :mod:`.world_loop` / :mod:`.world_kernels` -- the compound worlds' sites loop (world RK4,
  sensors, link, every site's step kernel; the couplings' kernel is :mod:`.couplings`);
* :mod:`.constrained` / :mod:`.constrained_kernels` -- the five-bar worlds (eqs. (15)-(16) with
  Baumgarte, RK4); :mod:`.constrained_model` / :mod:`.constrained_step` -- the constrained
  model's and actuation's blocks and the five-bar controller's step;
* :mod:`.multibody` / :mod:`.multibody_kernels` -- the Panda worlds' closed loop (table contact,
  push, RK4, vector sensors, the step kernel by address);
* :mod:`.simulate` -- :func:`simulate` / :func:`simulate_sites`, the assembler.

The Python controller (:mod:`slidingmodes.control`) is the readable definition; the engine
reproduces it (tests/test_engine_*.py compare the two). Importing this package imports numba
(the loops' modules define their kernels at import); the kernels compile, or load from numba's
cache, at their first call.
"""

from __future__ import annotations

from ..core.numba_cache import ensure_fresh as _ensure_fresh
from .loop import CompiledLoop, compile_loop
from .loop import unsupported_reason as loop_unsupported_reason
from .simulate import ENGINES, simulate, simulate_sites
from .step import CompiledController, FastStep, compile_step, require_supported, unsupported_reason
from .world_loop import CompiledWorldLoop, compile_world_loop
from .world_loop import unsupported_reason as world_unsupported_reason

_ensure_fresh()  # stale cached kernels removed before any of this package's loads

__all__ = [
    "ENGINES",
    "CompiledController",
    "CompiledLoop",
    "CompiledWorldLoop",
    "FastStep",
    "compile_loop",
    "compile_step",
    "compile_world_loop",
    "loop_unsupported_reason",
    "require_supported",
    "simulate",
    "simulate_sites",
    "unsupported_reason",
    "world_unsupported_reason",
]
