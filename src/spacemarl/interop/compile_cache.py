"""JAX's persistent compilation cache, on by default for users of the adapters.

Importing :mod:`spacemarl.interop` turns the cache on in the same folder as the runner's workers
(``~/.cache/spacemarl/jax``), so a new process (a SuperSuit or Ray copy, the next script) loads
the adapter's compiled ``reset``/``step`` instead of compiling them again. Precedence:

1. a cache folder already set in JAX's config (``jax.config.update("jax_compilation_cache_dir",
   …)`` before the import) is kept;
2. else ``JAX_COMPILATION_CACHE_DIR``, if set (JAX reads it itself);
3. else ``~/.cache/spacemarl/jax``.

``SPACEMARL_COMPILATION_CACHE=0`` leaves JAX's configuration alone. Programs that compile in
less than ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` (0.5 s here unless that variable is
set; JAX's own default is 1 s) are not written.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

MIN_COMPILE_TIME_S = 0.5


def default_cache_dir() -> Path:
    """``~/.cache/spacemarl/jax`` of the current ``HOME`` (the runner's default folder)."""
    return Path.home() / ".cache" / "spacemarl" / "jax"


def enable_compile_cache() -> str | None:
    """Turn JAX's persistent compilation cache on (see the module docstring).

    Returns:
        The cache folder in use, or ``None`` where ``SPACEMARL_COMPILATION_CACHE=0`` turned
        it off (and JAX's own setting, if any, is left as it was).
    """
    if os.environ.get("SPACEMARL_COMPILATION_CACHE", "1").strip() == "0":
        return None
    current = getattr(jax.config, "jax_compilation_cache_dir", None)
    if not current:
        current = os.environ.get("JAX_COMPILATION_CACHE_DIR") or str(default_cache_dir())
        jax.config.update("jax_compilation_cache_dir", current)
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    return str(current)
