"""Shared test setup: the plain-NumPy reference lives next to this file (``reference_rover``)."""

from __future__ import annotations

import os
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")

sys.path.insert(0, os.path.dirname(__file__))
