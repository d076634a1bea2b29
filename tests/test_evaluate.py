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
    return path, evaluate_sequence(path, num_envs=2, device="cpu", trace=True)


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


def test_trace_shows_the_controllers_forces_obey_its_qp_constraints(trot_run):
    """In closed loop, every step's QP forces lie in the friction pyramid and the normal-force bounds, are
    zero on legs the reference has in the air, and the commanded torques stay within the motor limits."""
    import numpy as np

    from locojump.assets.go2_description import go2_description
    from locojump.controllers.locojump_controller import ControllerConfig
    from locojump.reference.srb import planning_model_from_go2

    _, result = trot_run
    tr = result.trace
    T, N = result.com.shape[:2]
    assert tr["joint_pos"].shape == (T, N, 12) and tr["forces"].shape == (T, N, 4, 3)
    assert tr["foot_pos"].shape == (T, N, 4, 3) and tr["qp_status"].shape == (T, N)
    cfg = ControllerConfig()
    f = tr["forces"].astype(np.float64)
    f_max = cfg.f_max_scale * np.asarray(planning_model_from_go2(mu=cfg.mu).f_max)   # per leg [4] or one value
    fz, tol = f[..., 2], 1e-3 * float(np.max(f_max))
    assert (np.abs(f[..., :2]) <= cfg.mu * fz[..., None] + tol).all()
    assert (fz <= f_max + tol).all()
    swing = ~result.contact_ref
    assert swing.any() and np.abs(f[swing]).max() <= tol
    stance_fz = fz[result.contact_ref]
    assert (stance_fz[stance_fz > tol] >= cfg.f_min - tol).all()
    assert (np.abs(tr["torque"]) <= go2_description().torque_limits + 1e-4).all()
    # the tracker moves along the reference: its clock never runs backwards
    assert (np.diff(tr["ref_time"], axis=0) >= 0).all() and tr["ref_time"][-1].min() > 1.0


def test_cli_writes_a_trace_archive(trot_run, tmp_path):
    import numpy as np

    path, _ = trot_run
    out = tmp_path / "trace.npz"
    assert main(["--sequence", str(path), "--num_envs", "1", "--device", "cpu", "--trace", str(out)]) == 0
    with np.load(out) as z:
        assert {"t", "com", "com_ref", "contact", "rpy", "torque", "forces", "joint_pos", "ref_time"} <= set(z.files)
        assert z["torque"].shape[1:] == (1, 12) and z["t"].shape[0] == z["torque"].shape[0]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert main(["--sequence", str(path), "--device", "cpu", "--trace", str(tmp_path / "trace.txt")]) == 2
    assert not (tmp_path / "trace.txt").exists()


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


def test_cli_plot_errors_are_one_line_before_any_run(tmp_path, capsys, monkeypatch):
    """A policy's --plot on --sampled is refused, --trace stays refused for policies (and says only that),
    and a plot format matplotlib cannot write is refused before the run, model-based or policy."""
    import locojump.evaluate as evaluate
    import locojump.evaluate_policy as evaluate_policy

    def no_run(*args, **kwargs):
        raise AssertionError("a run started before its bad arguments were refused")

    for module, name in ((evaluate, "evaluate_sequence"), (evaluate_policy, "evaluate_run_on_sequence"),
                         (evaluate_policy, "evaluate_run_on_sampled")):
        monkeypatch.setattr(module, name, no_run)
    seq = tmp_path / "trot.yaml"
    seq.write_text(SHORT_TROT)
    policy = ["--policy", "pretrained", "--device", "cpu"]
    cases = [
        (["--sampled", "2", "--plot", str(tmp_path / "p.png"), *policy], "--plot draws one sequence"),
        (["--sequence", str(seq), "--trace", str(tmp_path / "t.npz"), *policy], "--trace is for the model-based"),
        (["--sequence", str(seq), "--plot", str(tmp_path / "p.txt"), *policy], "plots are written as .png"),
        (["--sequence", str(seq), "--plot", str(tmp_path / "p.txt"), "--device", "cpu"], "got 'p.txt'"),
    ]
    for args, message in cases:
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
        assert "--trace" not in args or "--plot" not in err       # the old message named both flags
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trot.yaml"]
