"""The homes of the built-in scenarios: one folder each, found by scanning.

A built-in scenario is a folder under ``slidingmodes/scenarios/`` (its name with ``-`` written
``_``, e.g. ``pzt_force_limit/`` for ``pzt-force-limit``) holding

* its experiment file ``experiment.toml`` (or ``study.toml`` for a study that runs many
  experiments), what ``slidingmodes export NAME`` writes, and
* its preset module ``preset.py``: the metrics, channels and figures of the experiment (for a
  study: the study runner).

The folders are data to this package: they are listed from the file system and their preset
modules are loaded by path (:func:`load_module`); nothing imports a built-in by name, and adding a
built-in is adding a folder.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from ..errors import ConfigError, UnknownNameError

#: the folder holding the built-in homes (package data of ``slidingmodes``)
BUILTIN_ROOT = Path(__file__).resolve().parent.parent / "scenarios"

#: the file names of a home: an experiment, or a study
HOME_FILES = ("experiment.toml", "study.toml")
PRESET_FILE = "preset.py"


def home_file(folder: Path) -> Path | None:
    """The experiment or study file of a home folder, or None if the folder is not a home."""
    for name in HOME_FILES:
        if (folder / name).is_file():
            return folder / name
    return None


def _homes(root: Path) -> list[tuple[str, Path, bool]]:
    """(scenario name, folder, whether it holds an experiment file) of every home under
    ``root``, in name order: one scan of the folder by ``os.scandir`` and a ``stat`` per file
    looked for (the same answers as ``Path.is_dir`` / ``Path.is_file``, without building a
    ``Path`` per question: a sweep seed looks its preset up twice)."""
    found = []
    with os.scandir(root) as entries:
        folders = sorted((e.name, e.path) for e in entries
                         if not e.name.startswith(("_", ".")) and e.is_dir())
    for name, path in folders:
        files = [os.path.isfile(os.path.join(path, f)) for f in HOME_FILES]
        if any(files):
            found.append((name.replace("_", "-"), root / name, files[0]))
    return found


def home_folders(root: Path = BUILTIN_ROOT) -> dict[str, Path]:
    """Every home under ``root``: scenario name (folder name, ``_`` read as ``-``) -> folder."""
    return {name: folder for name, folder, _ in _homes(root)}


def experiment_homes(root: Path = BUILTIN_ROOT) -> dict[str, Path]:
    """The homes under ``root`` that hold an experiment file (``experiment.toml``, not only a
    study): scenario name -> folder."""
    return {name: folder for name, folder, experiment in _homes(root) if experiment}


def home_folder(name: str, root: Path = BUILTIN_ROOT) -> Path:
    """The home of built-in ``name``; :class:`UnknownNameError` (nearest first) if none."""
    homes = home_folders(root)
    if name not in homes:
        raise UnknownNameError("scenario", name, homes)
    return homes[name]


_MODULES: dict[Path, ModuleType] = {}


def load_module(path: Path) -> ModuleType:
    """The Python module of file ``path``, executed once per process (a preset or a study).

    The module gets a private name derived from its path; it imports what it needs by absolute
    names (``slidingmodes.analysis ...``). Errors in it propagate (a broken preset is a bug)."""
    p = Path(path).resolve()
    mod = _MODULES.get(p)
    if mod is not None:
        return mod
    if not p.is_file():
        raise ConfigError(f"preset module not found: {p}")
    digest = hashlib.sha1(str(p).encode()).hexdigest()[:10]
    name = f"slidingmodes_home_{p.parent.name}_{p.stem}_{digest}"
    spec = importlib.util.spec_from_file_location(name, p)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py file always has one
        raise ConfigError(f"cannot load {p} as a Python module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses and pickling look modules up by name
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    _MODULES[p] = mod
    return mod
