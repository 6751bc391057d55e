"""The precompile helper imports the package from the folder the run imported it from, spelled
the same way: numba keys its cache files by a function's source path as imported, so a resolved
symlink would send the helper's kernels to cache entries the run never reads (each kernel
compiled twice: branch `lim` measured it through a symlinked folder)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import slidingmodes

SRC = Path(slidingmodes.__file__).parents[1]


def test_the_helper_imports_the_package_through_the_runs_spelling(tmp_path: Path) -> None:
    link = tmp_path / "linked-src"
    link.symlink_to(SRC, target_is_directory=True)
    code = ("import inspect; from slidingmodes.engine import kernels, precompile; "
            "print(precompile.package_root()); print(inspect.getfile(kernels.step_body))")
    env = {**os.environ, "PYTHONPATH": str(link)}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=300, check=True)
    root, kernel_file = r.stdout.split()
    assert Path(root) == link  # not the resolved SRC
    assert kernel_file.startswith(str(link) + os.sep)  # numba's key for the kernel's cache
