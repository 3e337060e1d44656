"""The log.bin reader, kept importable as `formation_log` for the scripts beside it.

The reader itself is `formation/log.py` (`formation.log`); this shim loads that file by path, so
`import formation_log` needs neither the built extension nor the `formation` package's
`__init__`. `python formation_log.py RUN_DIR` prints a log's gist, as `python -m formation.log`.
"""

import importlib.util
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location(
    "formation_log", Path(__file__).resolve().parent / "formation" / "log.py")
_module = importlib.util.module_from_spec(_spec)
if __name__ == "__main__":
    sys.modules["formation_log"] = _module
    _spec.loader.exec_module(_module)
    sys.exit(_module.main())
# Replacing our own sys.modules entry makes `import formation_log` hand back the loaded reader.
sys.modules[__name__] = _module
_spec.loader.exec_module(_module)
