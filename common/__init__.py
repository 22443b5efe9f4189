"""Small neutral building blocks every package may import (this package imports nothing of the project's own).

- :mod:`common.config` — the one config style: strict pydantic models, every problem of a file at once;
- :mod:`common.yamlio` — the one YAML reader (a key given twice is refused with both lines);
- :mod:`common.hints` — the one "did you mean" for unknown keys, ids and modes;
- :mod:`common.angles` — the one angle wrap of array code;
- :mod:`common.jitcache` — numba's on-disk cache kept honest for kernels that inline other files' kernels;
- :mod:`common.jsonsafe` — the one non-finite-to-JSON policy (NaN and infinities become ``null``).
"""
