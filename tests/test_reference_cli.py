"""`python -m locojump.reference build`: a valid npz and PNG, and clean failures."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _run(*args):
    return subprocess.run([sys.executable, "-m", "locojump.reference", "build", *map(str, args)],
                          cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)


def test_cli_writes_npz_and_png(tmp_path):
    out, png = tmp_path / "ref.npz", tmp_path / "ref.png"
    r = _run("--sequence", ROOT / "examples/sequences/single_pronk.yaml", "--out", out, "--plot", png)
    assert r.returncode == 0, r.stderr
    with np.load(out) as z:
        T = len(z["t"])
        for k in ("pos", "vel", "acc", "rpy", "omega"):
            assert z[k].shape == (T, 3) and np.isfinite(z[k]).all()
        assert z["contact"].shape == (T, 4) and z["contact"].dtype == bool
        assert z["segment"].shape == (T,) and float(z["dt"]) == 0.002
        segs = json.loads(str(z["segments"]))
        assert [s["type"] for s in segs] == ["stand", "approach", "jump", "transition", "stand"]
        assert z["terrain"].shape[1] == 3
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref.npz", "ref.png"]


def test_cli_fails_cleanly(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("primitives:\n  - {type: stand, duration: 0.5}\n  - {type: cartwheel}\n")
    out = tmp_path / "ref.npz"
    r = _run("--sequence", bad, "--out", out)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "primitives[1]" in r.stderr and "cartwheel" in r.stderr
    assert list(tmp_path.iterdir()) == [bad]
    r = _run("--sequence", tmp_path / "missing.yaml", "--out", out)
    assert r.returncode != 0 and "Traceback" not in r.stderr and not out.exists()
