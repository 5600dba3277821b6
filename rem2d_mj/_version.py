"""The package's version, in a leaf module that every layer may import (the store writes it to run.json)."""

from __future__ import annotations

__version__ = "0.1.0"
