"""What every benchmark shares: the machine header, timing, JSON results and number formats.

Timing protocol shared by the learner benchmarks (:func:`time_jitted`): the function is
lowered and compiled ahead of time (``compile_s``), called once (``first_call_s``: the first
execution, which may still pay one-off costs), then called ``repeats`` more times, each call
ending in ``block_until_ready``; the reported figure is the median of those calls. Parts of a
time split are timed in rounds (:func:`time_interleaved`), so that a change of the machine's
load falls on all of them alike.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import resource
import statistics
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spacemarl.storage import write_text_atomic

DEFAULT_RESULTS = "benchmarks/results"


# -- machine ---------------------------------------------------------------------------------
def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_header() -> dict[str, Any]:
    """Describe the machine and software that a benchmark ran on.

    Returns:
        A JSON-serialisable dict: ``cpu_model`` (from ``/proc/cpuinfo``), ``cpu_cores``
        (``os.cpu_count()``), ``cpu_cores_usable`` (this process's CPU affinity),
        ``load_average`` (1, 5, 15 min; the machines are shared), ``memory_total_mb``,
        ``jax_version``, ``jaxlib_version``, ``backend``, ``devices``,
        ``compilation_cache`` (JAX's persistent cache folder, ``None`` if off: compile times
        served from it are short), ``python_version``, ``platform`` and ``timestamp`` (UTC,
        ISO 8601).
    """
    import jax
    import jaxlib

    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 1
    try:
        memory_mb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    except (ValueError, OSError, AttributeError):
        memory_mb = float("nan")
    return {
        "cpu_model": _cpu_model(),
        "cpu_cores": os.cpu_count() or 1,
        "cpu_cores_usable": usable,
        "load_average": load_average(),
        "memory_total_mb": round(memory_mb),
        "jax_version": jax.__version__,
        "jaxlib_version": getattr(jaxlib, "__version__", "unknown"),
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "compilation_cache": getattr(jax.config, "jax_compilation_cache_dir", None) or None,
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "timestamp": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


def load_average() -> list[float]:
    """The 1-, 5- and 15-minute load averages (``[]`` where the OS does not report them)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (``ru_maxrss``), in MB (2**20 bytes)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024


# -- timing ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Timing:
    """Wall-clock seconds of one jitted function (protocol in the module docstring).

    Attributes:
        compile_s: lowering and XLA compilation, before any execution.
        first_call_s: the first execution of the compiled function.
        seconds: each of the ``repeats`` timed calls after the first.
        median_s: their median.
        memory: the compiled call's buffer sizes (:func:`compiled_memory`), or None.
    """

    compile_s: float
    first_call_s: float
    seconds: tuple[float, ...]
    memory: dict[str, int] | None = None

    @property
    def median_s(self) -> float:
        """Median of :attr:`seconds`."""
        return statistics.median(self.seconds)


MEMORY_FIELDS = ("argument", "output", "temp", "alias", "generated_code")


def compiled_memory(compiled: Any) -> dict[str, int] | None:
    """XLA's buffer sizes of a compiled function (``memory_analysis()``), in bytes, and
    ``peak = argument + output + temp − alias``: what one call holds at once on the device
    (None where the backend reports nothing)."""
    try:
        stats = compiled.memory_analysis()
    except (AttributeError, NotImplementedError, RuntimeError):
        return None
    if stats is None:
        return None
    out = {name: int(getattr(stats, f"{name}_size_in_bytes", 0)) for name in MEMORY_FIELDS}
    out["peak"] = out["argument"] + out["output"] + out["temp"] - out["alias"]
    return out


def time_jitted(
    fn: Callable[..., Any], arg_for: Callable[[int], Any], repeats: int, chain: bool = False
) -> Timing:
    """Compile ``jax.jit(fn)`` ahead of time, call it once, then time ``repeats`` calls.

    Args:
        fn: a pure function of one argument (a pytree).
        arg_for: ``arg_for(i)`` is the argument of call ``i`` (0: the first call; ``1 …
            repeats``: the timed ones), e.g. a fresh PRNG key per call.
        repeats: timed calls (≥ 1).
        chain: feed each call the first element of the previous call's output instead
            (``fn(state) -> (state, …)``: training continues from where it stopped);
            ``arg_for(0)`` is then the only argument drawn.

    Returns:
        :class:`Timing`.
    """
    return time_interleaved({"fn": (fn, arg_for)}, repeats, chain)["fn"]


def time_interleaved(
    parts: Mapping[str, tuple[Callable[..., Any], Callable[[int], Any]]],
    repeats: int,
    chain: bool = False,
) -> dict[str, Timing]:
    """:func:`time_jitted` of several functions whose times are compared with each other.

    Every part is compiled and called once first; then the timed calls go round the parts,
    ``repeats`` rounds, so that a change of the machine's load falls on all parts alike
    rather than on whichever was timed last.

    Args:
        parts: ``{name: (fn, arg_for)}`` as for :func:`time_jitted`.
        repeats: timed calls of each part (≥ 1).
        chain: as for :func:`time_jitted`, for every part.

    Returns:
        ``{name: Timing}``.
    """
    import jax

    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"time_jitted: repeats = {repeats!r} must be an integer ≥ 1")
    compiled, outs, compile_s, first_s = {}, {}, {}, {}
    for name, (fn, arg_for) in parts.items():
        arg = arg_for(0)
        t0 = time.perf_counter()
        compiled[name] = jax.jit(fn).lower(arg).compile()
        compile_s[name] = time.perf_counter() - t0
        t0 = time.perf_counter()
        outs[name] = jax.block_until_ready(compiled[name](arg))
        first_s[name] = time.perf_counter() - t0
    seconds: dict[str, list[float]] = {name: [] for name in parts}
    for r in range(repeats):
        for name, (_, arg_for) in parts.items():
            arg = outs[name][0] if chain else arg_for(r + 1)
            t0 = time.perf_counter()
            outs[name] = jax.block_until_ready(compiled[name](arg))
            seconds[name].append(time.perf_counter() - t0)
    return {
        name: Timing(
            compile_s[name], first_s[name], tuple(seconds[name]), compiled_memory(compiled[name])
        )
        for name in parts
    }


def ratio(value: float, reference: float) -> float:
    """``value / reference``: how many times ``reference`` a measured rate is (``nan`` if the
    reference is not a positive finite number)."""
    if not (math.isfinite(reference) and reference > 0):
        return math.nan
    return value / reference


# -- JSON ------------------------------------------------------------------------------------
def to_jsonable(value: Any) -> Any:
    """``value`` with NumPy/JAX arrays and scalars turned into lists and Python numbers.

    JSON has no ``inf``/``nan``: they become the strings ``"inf"``, ``"-inf"``, ``"nan"``
    (:func:`from_jsonable` reads them back).
    """
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if hasattr(value, "__array__") and not isinstance(value, str | bytes):
        return to_jsonable(np.asarray(value).tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def from_jsonable(value: Any) -> Any:
    """Undo :func:`to_jsonable`'s string spelling of ``inf``/``-inf``/``nan``."""
    if isinstance(value, dict):
        return {k: from_jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_jsonable(v) for v in value]
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def save_result(
    result: Mapping[str, Any],
    directory: str | os.PathLike[str] = DEFAULT_RESULTS,
    name: str | None = None,
) -> Path:
    """Write ``result`` as indented JSON to ``directory`` under a timestamped name (atomically).

    Args:
        result: a benchmark result (any JSON-serialisable mapping).
        directory: output folder (created if missing).
        name: file stem before the timestamp (default: ``bench_<env_id>``).

    Returns:
        The path written, ``<directory>/<name>_<YYYYmmdd-HHMMSS>.json`` (a counter is added
        if that exists already).
    """
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    stem = name or f"bench_{result.get('env_id', 'env')}"
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = folder / f"{stem}_{stamp}.json"
    counter = 1
    while path.exists():
        path = folder / f"{stem}_{stamp}_{counter}.json"
        counter += 1
    return write_text_atomic(path, json.dumps(to_jsonable(result), indent=2) + "\n")


# -- command-line values ---------------------------------------------------------------------
def parse_setting(text: str) -> tuple[str, Any]:
    """``"NAME=VALUE"`` → ``(NAME, VALUE)``; VALUE is read as JSON (``inf`` allowed), else kept
    as a bare string (``reward=global``)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    name, raw = text.split("=", 1)
    if not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return name.strip(), from_jsonable(value)


def parse_positive_ints(text: str) -> tuple[int, ...]:
    """``"1,64,1024"`` → ``(1, 64, 1024)``; every entry must be a positive integer."""
    try:
        values = tuple(int(b) for b in text.split(",") if b.strip())
    except ValueError as err:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers like 1,64,1024: {text!r}"
        ) from err
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers: {text!r}")
    return values


def positive_int(text: str) -> int:
    """An ``argparse`` type: an integer ≥ 1."""
    try:
        value = int(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {text!r}") from err
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer ≥ 1, got {value}")
    return value


# -- formats ---------------------------------------------------------------------------------
def format_rate(x: float | None) -> str:
    """A throughput in three significant figures (``1.23e+05``); ``-`` for ``None``/``nan``."""
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.3g}" if x < 1e4 else f"{x:.2e}"


def format_machine(machine: Mapping[str, Any]) -> str:
    """One line describing :func:`machine_header`'s dict."""
    load = machine.get("load_average") or []
    load_s = f", load {'/'.join(str(x) for x in load)}" if load else ""
    return (
        f"{machine.get('cpu_model')} ({machine.get('cpu_cores')} cores{load_s}), "
        f"JAX {machine.get('jax_version')} ({machine.get('backend')}), "
        f"Python {machine.get('python_version')}, {machine.get('platform')}"
    )
