from ..core.numba_cache import ensure_fresh as _ensure_fresh

_ensure_fresh()  # stale cached kernels removed before any of this package's loads
