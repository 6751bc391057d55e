"""Environment models: contacts, load cells and (in later modules) operators."""

from ..core.numba_cache import ensure_fresh as _ensure_fresh
from .contact import UnilateralSpring

_ensure_fresh()  # stale cached kernels removed before any of this package's loads

__all__ = ["UnilateralSpring"]
