"""Tests of daejnea.viz.plots: the PNG files of figs 6-10 and the data they draw."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from daejnea.core.errors import ParameterError, ShapeError
from daejnea.viz import plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _assert_png(path, min_size=(400, 300)):
    assert path.is_file() and path.stat().st_size > 0, path
    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size[0] >= min_size[0] and im.size[1] >= min_size[1], im.size
        pixels = np.asarray(im.convert("L"))
    assert pixels.std() > 5, f"{path} looks blank"  # something is drawn


def _joint_series(t, n=3):
    k = np.arange(1, n + 1)
    q = np.sin(np.outer(t, k))
    dq = np.cos(np.outer(t, k)) * k
    return q, dq


def test_joint_comparison_writes_positions_and_errors(tmp_path):
    t = np.linspace(0.0, 1.0, 201)
    q, dq = _joint_series(t)
    series = {"EJNEA plant": (q, dq), "MuJoCo": (q + 1e-3 * t[:, None], dq + 1e-3)}
    paths = plots.plot_joint_comparison(tmp_path / "out" / "fig6", t, series, ["j1", "j2", "j3"],
                                        "Section V.A")
    assert paths == [tmp_path / "out" / "fig6_positions.png", tmp_path / "out" / "fig6_errors.png"]
    for p in paths:
        _assert_png(p)


def test_joint_comparison_single_series_has_no_error_figure(tmp_path):
    t = np.linspace(0.0, 1.0, 50)
    paths = plots.plot_joint_comparison(tmp_path / "one", t, {"plant": _joint_series(t)})
    assert paths == [tmp_path / "one_positions.png"]
    _assert_png(paths[0])
    assert not (tmp_path / "one_errors.png").exists()


def test_joint_comparison_draws_the_differences_against_the_first_series(tmp_path, monkeypatch):
    """The error axes hold exactly q_s - q_ref and dq_s - dq_ref (read back from the artists)."""
    from matplotlib.figure import Figure

    drawn = []
    save = Figure.savefig

    def spy(self, *args, **kwargs):
        drawn.append(self)
        return save(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 2.0, 101)
    q, dq = _joint_series(t, n=2)
    dq_other = dq + rng.normal(scale=1e-4, size=dq.shape)
    q_other = q + rng.normal(scale=1e-3, size=q.shape)
    plots.plot_joint_comparison(tmp_path / "f", t, {"ref": (q, dq), "other": (q_other, dq_other)})
    errors_fig = drawn[1]
    ax_e, ax_de = errors_fig.axes[:2]
    for ax, expected in ((ax_e, q_other - q), (ax_de, dq_other - dq)):
        lines = ax.get_lines()
        assert len(lines) == 2
        for j, line in enumerate(lines):
            np.testing.assert_array_equal(line.get_xdata(), t)
            np.testing.assert_allclose(line.get_ydata(), expected[:, j], rtol=0, atol=0)
        assert "[rad" in ax.get_ylabel()


def test_object_tracking_writes_three_pngs(tmp_path):
    t = np.linspace(0.0, 1.0, 1001)
    dz_d = -0.3 * np.sin(2 * np.pi * t)
    z_d = 0.3 / (2 * np.pi) * (np.cos(2 * np.pi * t) - 1.0)
    runs = {"DA-EJNEA + FL": (z_d + 1e-7 * t, dz_d + 1e-7), "RNEA + CT": (z_d + 1e-2 * t, dz_d + 1e-2)}
    for log in (False, True):
        prefix = tmp_path / f"fig8_log{log}"
        paths = plots.plot_object_tracking(prefix, t, (z_d, dz_d), runs, log_errors=log)
        names = [p.name for p in paths]
        assert names == [f"{prefix.name}_object_z.png", f"{prefix.name}_position_error.png",
                         f"{prefix.name}_velocity_error.png"]
        for p in paths:
            _assert_png(p)
    paths = plots.plot_object_tracking(tmp_path / "x", t, (z_d, dz_d), runs, axis_label="x")
    assert paths[0].name == "x_object_x.png"


def test_object_tracking_errors_get_one_subplot_each_with_its_own_scale(tmp_path, monkeypatch):
    """Errors 1e-7 and 1e-2 apart: each controller's subplot spans its own error."""
    from matplotlib.figure import Figure

    drawn = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (drawn.append(self), save(self, *a, **k))[1])
    t = np.linspace(0.0, 1.0, 101)
    z_d, dz_d = np.cos(t), -np.sin(t)
    e_small, e_big = 1e-7 * np.sin(7 * t), 1e-2 * np.sin(7 * t)
    plots.plot_object_tracking(tmp_path / "p", t, (z_d, dz_d),
                               {"small": (z_d + e_small, dz_d), "big": (z_d + e_big, dz_d)})
    position_fig = drawn[1]
    ax_small, ax_big = position_fig.axes[:2]
    np.testing.assert_allclose(ax_small.get_lines()[0].get_ydata(), e_small, rtol=0, atol=4e-16)
    np.testing.assert_allclose(ax_big.get_lines()[0].get_ydata(), e_big, rtol=0, atol=4e-16)
    for ax, peak in ((ax_small, 1e-7), (ax_big, 1e-2)):
        lo, hi = ax.get_ylim()
        assert peak < hi < 1.5 * peak and -1.5 * peak < lo < -peak * 0.9, (lo, hi)
        assert "[m]" in ax.get_ylabel()


def test_shape_errors(tmp_path):
    t = np.linspace(0.0, 1.0, 10)
    q = np.zeros((10, 2))
    with pytest.raises(ShapeError, match="expected shape"):
        plots.plot_joint_comparison(tmp_path / "a", t, {"a": (q, np.zeros((10, 3)))})
    with pytest.raises(ShapeError, match="joint_labels"):
        plots.plot_joint_comparison(tmp_path / "a", t, {"a": (q, q)}, ["only one"])
    with pytest.raises(ParameterError, match="empty"):
        plots.plot_joint_comparison(tmp_path / "a", t, {})
    with pytest.raises(ShapeError, match="run 'c'"):
        plots.plot_object_tracking(tmp_path / "b", t, (t, t), {"c": (t[:5], t)})
    with pytest.raises(ShapeError, match="non-finite"):
        plots.plot_object_tracking(tmp_path / "b", t, (t, np.full(10, np.nan)), {"c": (t, t)})
    assert not list(tmp_path.iterdir())  # nothing written on bad input


def test_object_tracking_frames_the_desired_motion_when_a_run_diverges(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    drawn = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (drawn.append(self), save(self, *a, **k))[1])
    t = np.linspace(0.0, 1.0, 101)
    z_d, dz_d = 0.5 + 0.05 * np.cos(2 * np.pi * t), -0.1 * np.pi * np.sin(2 * np.pi * t)
    wild = np.exp(20 * t)  # a diverging run, only 60 samples long
    plots.plot_object_tracking(tmp_path / "d", t, (z_d, dz_d),
                               {"good": (z_d, dz_d), "bad": (z_d[:60] + wild[:60], dz_d[:60] + wild[:60])})
    ax_v, ax_p = drawn[0].axes
    for ax, wanted in ((ax_v, dz_d), (ax_p, z_d)):
        span = wanted.max() - wanted.min()
        np.testing.assert_allclose(ax.get_ylim(), (wanted.min() - span, wanted.max() + span), rtol=1e-12)
        labels = [line.get_label() for line in ax.get_lines()]
        assert labels == ["desired", "good", "bad (leaves the axes)"]
    plots.plot_object_tracking(tmp_path / "e", t, (z_d, dz_d), {"good": (z_d, dz_d)})
    assert "leaves" not in " ".join(line.get_label() for line in drawn[3].axes[1].get_lines())


@pytest.mark.parametrize("process", [True, False], ids=["own process", "this process"])
def test_background_plots_write_the_figures_and_pass_errors_back(tmp_path, process):
    from daejnea.viz.background import BackgroundPlots
    from daejnea.viz.plots import plot_object_tracking

    t = np.linspace(0.0, 1.0, 101)
    runs = {"fl": (np.sin(t), np.cos(t))}
    with BackgroundPlots(process=process) as plots:
        job = plots.submit(plot_object_tracking, tmp_path / "bg", t, (np.sin(t), np.cos(t)), runs)
        bad = plots.submit(plot_object_tracking, tmp_path / "bad", t, (np.sin(t),), runs)
        with pytest.raises(ShapeError, match=r"desired: expected a pair \(x_d, dx_d\), got 1 items"):
            bad.result()  # read before the earlier job's answer
        paths = job.result()
    assert [p.name for p in paths] == ["bg_object_z.png", "bg_position_error.png", "bg_velocity_error.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
