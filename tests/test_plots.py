"""The tracking and reference figures: axes that fit the motion, one leg order, touchdowns marked,
metrics in the title."""

import numpy as np
import pytest

from locojump import LEG_NAMES
from locojump.evaluate import EvaluationResult
from locojump.plot_style import flight_touchdowns
from locojump.tracking_plot import plot_result

MARGIN = 0.15   # m: the most the x-axis may extend past the motion on either side


def _leg_labels_top_down(ax) -> list[str]:
    ticks = ax.get_yticks()
    labels = [t.get_text() for t in ax.get_yticklabels()]
    return [labels[i] for i in np.argsort(ticks)[::-1]]


@pytest.fixture
def result():
    """A synthetic 1.1 m run with one jump (flight 0.4-0.6 s) over terrain from -1 to 2.1 m (the issue's case)."""
    dt, n_env = 0.002, 2
    t = np.arange(0.0, 1.0, dt)
    x = 1.1 * t
    z = 0.32 + np.where((t > 0.4) & (t < 0.6), 0.1 * np.sin(np.pi * (t - 0.4) / 0.2), 0.0)
    com_ref = np.stack([x, 0 * x, z], axis=-1)[:, None].repeat(n_env, 1)
    com = com_ref + np.array([-0.02, 0.0, -0.01])
    contact = np.ones((len(t), n_env, 4), dtype=bool)
    contact[(t > 0.4) & (t < 0.6)] = False
    metrics = {"sequence": "examples/sequences/x.yaml", "num_envs": n_env, "position_mse": 0.0012,
               "velocity_mse": 0.02, "orientation_mse": 0.003, "falls": 0, "completed": 1.0,
               "landing_errors": [0.05]}
    vel = np.gradient(com, dt, axis=0)
    return EvaluationResult(metrics, t, com, com_ref, vel, vel, contact, contact,
                            np.array([[-1.0, 2.1, 0.0]]), landing_targets=np.array([[0.66, 0.0, 0.32]]))


def test_tracking_plot_fits_the_motion_marks_touchdowns_and_titles_the_metrics(result):
    import matplotlib.pyplot as plt

    fig = plot_result(result)
    path_ax, contact_ax = fig.axes[0], fig.axes[3]
    lo, hi = path_ax.get_xlim()
    x = np.concatenate([result.com[..., 0].ravel(), result.com_ref[..., 0].ravel()])
    assert x.min() - MARGIN <= lo <= x.min() and x.max() <= hi <= x.max() + MARGIN
    labels = {line.get_label(): line for line in path_ax.get_lines()}
    planned = labels["planned touchdown"].get_xydata()
    actual = labels["actual touchdown"].get_xydata()
    assert np.allclose(planned, [[0.66, 0.32]])
    assert len(actual) == 2 and np.allclose(actual[:, 0], 1.1 * 0.6 - 0.02, atol=0.01)  # one per env, at landing
    title = path_ax.get_title()
    assert "position MSE 0.0012" in title and "falls 0/2" in title and "0.050 m" in title
    assert _leg_labels_top_down(contact_ax) == list(LEG_NAMES)
    plt.close(fig)


def test_cli_plot_is_written_atomically(result, tmp_path):
    plot_result(result, tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["p.png"]


def test_reference_plot_fits_the_motion_and_uses_the_same_leg_order(tmp_path):
    import matplotlib.pyplot as plt

    from locojump.reference import ReferenceConfig, build_reference, load_sequence
    from locojump.reference.plot import plot_reference

    path = tmp_path / "trot.yaml"
    path.write_text("primitives:\n  - {type: stand, duration: 0.2}\n  - {type: trot, duration: 1.0, speed: 0.6}\n")
    spec = load_sequence(path)
    ref = build_reference(spec, cfg=ReferenceConfig(optimize_transitions=False))
    fig = plot_reference(ref)
    lo, hi = fig.axes[0].get_xlim()
    x = ref.pos[:, 0]
    assert x.min() - MARGIN <= lo <= x.min() and x.max() <= hi <= x.max() + MARGIN
    assert ref.terrain.blocks[:, 0].min() < lo and ref.terrain.blocks[:, 1].max() > hi   # terrain is wider
    assert _leg_labels_top_down(fig.axes[2]) == list(LEG_NAMES)
    plt.close(fig)


def test_flight_touchdowns_ignore_short_gaps():
    contact = np.ones((100, 4), dtype=bool)
    contact[10:15] = False      # 10 ms: a trot's gap, not a flight
    contact[40:80] = False      # 80 ms of flight
    assert flight_touchdowns(contact, 0.002, min_flight=0.05).tolist() == [80]
