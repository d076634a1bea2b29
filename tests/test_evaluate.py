"""Model-based tracking end to end on the CPU: MuJoCo Warp physics, tracker, controller, metrics."""

import json
import subprocess
import sys

import pytest

from locojump.evaluate import evaluate_sequence, main

SHORT_TROT = """
primitives:
  - {type: stand, duration: 0.2}
  - {type: trot, duration: 1.2, speed: 0.5}
  - {type: stand, duration: 0.2}
"""


@pytest.fixture(scope="module")
def trot_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("seq") / "short_trot.yaml"
    path.write_text(SHORT_TROT)
    return path, evaluate_sequence(path, num_envs=2, device="cpu")


def test_short_trot_is_tracked_within_the_reports_error(trot_run):
    _, result = trot_run
    m = result.metrics
    assert m["falls"] == 0 and m["completed"] == 1.0
    assert m["position_mse"] < 0.0032          # the report's trotting figure, m^2
    assert m["qp_status_failures"] == 0 and m["overflow_worlds"] == 0
    assert 0 < m["max_torque_ratio"] <= 1.0
    # the robot really moved forward with the reference (not standing still at low error)
    distance = result.com[-1, :, 0] - result.com[0, :, 0]
    reference = result.com_ref[-1, 0, 0] - result.com_ref[0, 0, 0]
    assert reference > 0.4 and (abs(distance - reference) < 0.1).all()


def test_cli_writes_json_and_plot(trot_run, tmp_path):
    path, _ = trot_run
    out, png = tmp_path / "m.json", tmp_path / "m.png"
    assert main(["--sequence", str(path), "--num_envs", "1", "--device", "cpu", "--json", str(out),
                 "--plot", str(png)]) == 0
    metrics = json.loads(out.read_text())
    assert {"position_mse", "velocity_mse", "orientation_mse", "falls", "completed", "landing_errors",
            "max_torque_ratio", "qp_status_failures"} <= metrics.keys()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_cli_bad_input_is_one_clear_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("primitives:\n  - {type: cartwheel, duration: 1.0}\n")
    proc = subprocess.run([sys.executable, "-m", "locojump.evaluate", "--sequence", str(bad), "--device", "cpu",
                           "--json", str(tmp_path / "x.json")], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "cartwheel" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.json").exists()


def test_single_pronk_example_lands_within_the_reports_error():
    """The report's single pronk with optimised transition: 0.0017 m^2 position MSE."""
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "sequences" / "single_pronk.yaml"
    m = evaluate_sequence(example, num_envs=1, device="cpu").metrics
    assert m["falls"] == 0 and m["completed"] == 1.0
    assert m["position_mse"] <= 0.0017
    assert len(m["landing_errors"]) == 1 and m["landing_errors"][0] < 0.15
