"""Provenance of a run: command, commit, lock-file hash, JAX version and device."""

from __future__ import annotations

import hashlib
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import jax


def _git(*args: str) -> str:
    try:
        out = subprocess.run(
            ["git", *args], capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() or "unknown"


def cpu_model() -> str:
    """The CPU model from /proc/cpuinfo (or the platform's processor string)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def lock_hash(root: Path | None = None) -> str:
    """SHA-256 (first 16 hex digits) of ``requirements.lock`` in the repository root."""
    base = root or Path(_git("rev-parse", "--show-toplevel") or ".")
    lock = base / "requirements.lock"
    if not lock.exists():
        return "no lock file"
    return hashlib.sha256(lock.read_bytes()).hexdigest()[:16]


def provenance(command: list[str] | None = None) -> dict[str, Any]:
    """A dictionary describing how and where this run happened."""
    dirty = _git("status", "--porcelain")
    devices = jax.devices()
    return {
        "command": shlex.join(command if command is not None else sys.argv),
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": dirty not in ("", "unknown"),
        "lock_sha256": lock_hash(),
        "python": platform.python_version(),
        "jax_version": jax.__version__,
        "jax_backend": jax.default_backend(),
        "devices": [str(d) for d in devices],
        "device_kind": devices[0].device_kind if devices else "unknown",
        "cpu": cpu_model(),
        "cores": _cores(),
        "platform": platform.platform(),
    }


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def provenance_markdown(info: dict[str, Any]) -> str:
    """The provenance block that starts every report."""
    dirty = " (with uncommitted changes)" if info["git_dirty"] else ""
    return "\n".join(
        [
            "## Provenance",
            "",
            f"- command: `{info['command']}`",
            f"- git commit: `{info['git_commit']}`{dirty}",
            f"- lock file sha256: `{info['lock_sha256']}`",
            f"- JAX {info['jax_version']}, backend `{info['jax_backend']}`, "
            f"devices {info['devices']}",
            f"- CPU: {info['cpu']} ({info['cores']} cores); Python {info['python']}; "
            f"{info['platform']}",
            "",
        ]
    )
