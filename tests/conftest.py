"""Shared test setup: the plain-NumPy reference ``reference_rover`` lives next to this file."""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
