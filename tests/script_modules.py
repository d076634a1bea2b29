"""The repository's train.py and play.py as modules, for tests that call their `main` and parsers."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_script(name: str):
    """`<repo>/<name>.py` imported under a private module name (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(f"locojump_script_{name}", ROOT / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
