"""slabsph benchmark suite: ``python -m benchmarks [--quick] [--threads 1,2] [--json FILE]``.

Run from the repository root. See ``benchmarks/README.md`` for the cases and the JSON
layout (``"schema": 1``).
"""

SCHEMA_VERSION = 1
