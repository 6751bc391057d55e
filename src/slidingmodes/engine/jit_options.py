"""numba options shared by the jitted functions of the engine that only compiled code calls: the
step kernel's parts (:mod:`.kernels`, :mod:`.step_parts`, :mod:`.laws`), the limits' blocks'
steps (:mod:`.limited`, :mod:`.limited_box`), the dense kernels (:mod:`.linalg`,
:mod:`.hierarchy`, :mod:`.kinematics`) and the world kernels' callees
(:mod:`.constrained_kernels`, :mod:`.multibody_kernels`, :mod:`.world_kernels`,
:mod:`.couplings`).

:data:`CALLEE` is for a jitted function that only other compiled code calls, never Python: numba
then builds no CPython wrapper (the unboxing of each array argument and the boxing of the
result) and no C wrapper for it, code that its library would otherwise lower, optimize and turn
into machine code in every first run (the step kernel's libraries: 10 543 LLVM IR instructions
to optimize against 11 796 with the wrappers; docs/performance.md). Such a function must never
be called from Python: numba's entry point for it has the address 0, and a call from Python
crashes the process (numba 0.68 here, with or without the link-only libraries below).

**Link-only libraries** (:func:`install_link_only`, installed when this module is imported, so
before any function that uses :data:`CALLEE` is compiled). numba finalizes the library of every
function it compiles -- links the libraries of its callees, optimizes the whole module and
generates its machine code -- also for a function without any wrapper, whose code can only ever
run linked into a caller, whose library then optimizes it again and generates its machine code.
With this installed, the library of such a function of this package is *link-only*: when a
caller first links it, its callees are linked into it and the whole is optimized exactly as
numba's finalization does it, so its callers link the same module as without this and get the
same machine code; only the function's own machine code is not generated. It is generated only
if something asks for it (numba then finishes the finalization), and it is not written to
numba's cache (a cache entry is machine code: its callers' entries hold its code). Every result
is the same bit for bit (``tests/golden/check_golden.py``), the 1-DOF loop executes the same
instructions, and the first runs' compile CPU is lower (docs/performance.md, "Link-only
libraries").

It changes how numba finalizes a library, so it is installed only on the numba versions whose
internals it was written and tested against (:data:`LINK_ONLY_NUMBA`), and only for functions
of the modules named in :data:`LINK_ONLY_MODULES`; any other function of the process, the
user's own numba code too, compiles exactly as numba does it. ``SLIDINGMODES_LINK_ONLY=0``
turns it off (:data:`ENV`).
"""

from __future__ import annotations

import ctypes
import importlib
import os
from typing import Any

#: the options of a jitted function called only from compiled code (module docstring)
CALLEE: dict[str, Any] = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}

#: the environment variable that turns the link-only libraries off ("0")
ENV = "SLIDINGMODES_LINK_ONLY"
#: the numba versions (major, minor) whose finalization :func:`install_link_only` changes
LINK_ONLY_NUMBA = ((0, 68),)
#: the prefixes of the modules whose wrapper-less functions get link-only libraries
LINK_ONLY_MODULES: list[str] = ["slidingmodes."]
#: (codegen, name, environment) of each link-only function: its environment's address is
#: written into the symbol once a caller's machine code defines it (:func:`_set_environments`)
_environments: list[tuple[Any, str, Any]] = []
#: whether :func:`install_link_only` installed it (one entry once it has run)
_installed: list[bool] = []
#: how many libraries were link-only, and how many of them were finalized after all
stats = {"link_only": 0, "finalized_later": 0}


def install_link_only() -> bool:
    """Install the link-only libraries (module docstring) once per process; True when they are
    in use (numba's version is one of :data:`LINK_ONLY_NUMBA` and :data:`ENV` is not "0")."""
    if not _installed:
        _installed.append(os.environ.get(ENV, "1") != "0" and _install())
    return _installed[0]


def _is_link_only(library: Any) -> bool:
    return bool(getattr(library, "_sm_link_only", False))


def _set_environments(codegen: Any) -> None:
    """Write each link-only function's environment into its symbol where the machine code of
    this process now defines one (numba writes it when it finalizes the function's library)."""
    for cg, name, env in _environments:
        if cg is codegen:
            address = cg._engine.get_global_value_address(name)
            if address:
                ctypes.c_void_p.from_address(address).value = id(env)


def _defines(library: Any, name: str) -> bool:
    try:
        library._final_module.get_function(name)
    except NameError:
        return False
    return True


def _install() -> bool:
    import numba

    try:
        version = tuple(int(x) for x in numba.__version__.split(".")[:2])
    except ValueError:
        return False
    if version not in LINK_ONLY_NUMBA:
        return False
    from llvmlite import binding as ll
    _dynfunc = importlib.import_module("numba._dynfunc")
    from numba.core import caching, codegen, cpu

    library_class = codegen.CPUCodeLibrary
    numba_finalize = library_class.finalize
    numba_module_for_linking = library_class._get_module_for_linking
    numba_executable = cpu.CPUContext.get_executable
    numba_save = caching.Cache._save_overload

    def finalize(self: Any) -> None:
        if getattr(self, "_sm_linked", False):  # a link-only library whose code is needed
            stats["finalized_later"] += 1
            self._codegen._check_llvm_bugs()
            self._raise_if_finalized()
            self._finalize_final_module()  # linked and optimized already
        else:
            numba_finalize(self)
        _set_environments(self._codegen)

    def module_for_linking(self: Any) -> Any:
        if not _is_link_only(self) or self._finalized or self._shared_module is not None:
            return numba_module_for_linking(self)
        # its callees linked in and the whole optimized, as numba's finalization does, so its
        # callers link the same module as without this (the same machine code); only its own
        # machine code is not generated
        seen: set[int] = set()
        for other in self._linking_libraries:
            if id(other) not in seen:
                seen.add(id(other))
                self._reload_init.update(other._reload_init)
                self._final_module.link_in(other._get_module_for_linking(), preserve=True)
        self._optimize_final_module()
        self._final_module.verify()
        self._sm_linked = True
        module = self._final_module.clone()
        for fn in module.functions:  # as numba's: callers may define them again, and inline them
            if not fn.is_declaration and fn.linkage == ll.Linkage.external:
                fn.linkage = "linkonce_odr"
        self._shared_module = module
        return module

    def add_linking_library(self: Any, library: Any) -> None:
        if not _is_link_only(library):
            library._ensure_finalized()
        self._linking_libraries.append(library)

    def get_executable(self: Any, library: Any, fndesc: Any, env: Any) -> Any:
        if (library._finalized
                or not any(str(fndesc.modname).startswith(p) for p in LINK_ONLY_MODULES)
                or _defines(library, fndesc.llvm_cpython_wrapper_name)
                or _defines(library, fndesc.llvm_cfunc_wrapper_name)):
            return numba_executable(self, library, fndesc, env)
        # no wrapper: nothing can call it but compiled callers (numba's entry point for such a
        # function has the address 0 too)
        library._sm_link_only = True
        stats["link_only"] += 1
        _environments.append((library.codegen, self.get_env_name(fndesc), env))
        return _dynfunc.make_function(fndesc.lookup_module(), fndesc.qualname.split(".")[-1],
                                      f"compiled wrapper for {fndesc.qualname!r}", 0, env,
                                      (library,))

    def save_overload(self: Any, sig: Any, data: Any) -> None:
        library = getattr(data, "library", None)
        if library is not None and _is_link_only(library) and not library._finalized:
            return  # no machine code to cache: its callers' cache entries hold its code
        numba_save(self, sig, data)

    for owner, name, function in ((library_class, "finalize", finalize),
                                  (library_class, "_get_module_for_linking", module_for_linking),
                                  (library_class, "add_linking_library", add_linking_library),
                                  (cpu.CPUContext, "get_executable", get_executable),
                                  (caching.Cache, "_save_overload", save_overload)):
        setattr(owner, name, function)
    return True


install_link_only()
