"""Write the JSON Schemas of the blueprint, genome and run-configuration formats into schemas/.

    .venv/bin/python scripts/make_schemas.py

Run it after changing a format, a range or a configuration key: tests/test_schema.py fails while
the shipped files differ from what rem2d_mj.schema builds.
"""

from __future__ import annotations

from pathlib import Path

from rem2d_mj.schema import write_schemas

if __name__ == "__main__":
    for path in write_schemas(Path(__file__).resolve().parents[1] / "schemas"):
        print(path)
