"""Plots and animation only read a Result: the lines drawn are the result's arrays, the files
written are valid images, the body frame is rotated by the paper's R, and the `animate`
command reports a bad run directory in one line with exit code 2."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

import quadctl
from quadctl.cli import cli
from quadctl.plotting import figures as F
from quadctl.plotting.animate import RunDataError, animate, body_points, frame_indices, rotation

SHORT = {"sim.duration": 3.0}


@pytest.fixture(scope="module")
def asmc():
    return quadctl.simulate(quadctl.load_scenario("paper-asmc", overrides=SHORT))


@pytest.fixture(scope="module")
def asmc_noise():
    return quadctl.simulate(quadctl.load_scenario("paper-asmc-noise", overrides=SHORT))


@pytest.fixture(scope="module")
def fl():
    return quadctl.simulate(quadctl.load_scenario("paper-fl", overrides=SHORT))


@pytest.fixture(scope="module")
def fl_diverged():
    r = quadctl.simulate(quadctl.load_scenario("paper-fl-literal", overrides=SHORT))
    assert r.status == "diverged"
    return r


def runner() -> CliRunner:
    try:
        return CliRunner(mix_stderr=False)     # click < 8.2
    except TypeError:
        return CliRunner()                     # click >= 8.2 keeps stderr apart


def _valid_png(path):
    assert path.is_file() and path.stat().st_size > 0
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.mode in ("RGB", "RGBA")
        assert im.size[0] > 300 and im.size[1] > 200


# ---------------------------------------------------------------- run figures

def test_run_figures_sliding_mode_writes_five_valid_pngs(asmc, tmp_path):
    paths = F.run_figures(asmc, tmp_path)
    assert [p.name for p in paths] == ["path3d.png", "states.png", "inputs.png", "slack.png",
                                       "ground_effect.png"]
    for p in paths:
        _valid_png(p)
    assert not list(tmp_path.glob("*.part")) and not list(tmp_path.glob(".*"))


def test_run_figures_fl_writes_three(fl, tmp_path):
    paths = F.run_figures(fl, tmp_path)
    assert [p.name for p in paths] == ["path3d.png", "states.png", "inputs.png"]
    for p in paths:
        _valid_png(p)


def test_result_save_with_figures_calls_run_figures(asmc, tmp_path):
    asmc.save(tmp_path, figures=True)
    assert (tmp_path / "slack.png").is_file() and (tmp_path / "timeseries.csv").is_file()


# ---------------------------------------------------------------- the lines are the data

def test_states_sliding_mode_draws_the_result(asmc):
    fig = F.states(asmc)
    axes = fig.axes
    assert len(axes) == 6
    for i in range(3):      # (a)-(c): vehicle solid, then the reference dotted
        vehicle, desired = axes[i].lines[0], axes[i].lines[1]
        np.testing.assert_array_equal(vehicle.get_xdata(), asmc.t)
        np.testing.assert_array_equal(vehicle.get_ydata(), asmc.x[:, i])
        np.testing.assert_array_equal(desired.get_ydata(), asmc.reference[:, i])
        assert vehicle.get_linestyle() == "-" and desired.get_linestyle() == ":"
    # (d), (e): degrees, desired roll/pitch are the command-filter outputs phi_d, theta_d.
    np.testing.assert_allclose(axes[3].lines[0].get_ydata(), np.degrees(asmc.x[:, 3]))
    np.testing.assert_allclose(axes[3].lines[1].get_ydata(), np.degrees(asmc.internal("phi_d")))
    np.testing.assert_allclose(axes[4].lines[1].get_ydata(),
                               np.degrees(asmc.internal("theta_d")))
    # (f): desired yaw is reference column 15.
    np.testing.assert_allclose(axes[5].lines[1].get_ydata(), np.degrees(asmc.reference[:, 15]))


def test_states_fl_has_no_desired_roll_pitch(fl):
    axes = F.states(fl).axes
    assert len(axes[3].lines) == 1 and len(axes[4].lines) == 1     # internal dynamics
    assert len(axes[5].lines) == 2
    np.testing.assert_allclose(axes[4].lines[0].get_ydata(), np.degrees(fl.x[:, 4]))


def test_inputs_draw_u(fl):
    axes = F.inputs(fl).axes
    for i in range(4):
        np.testing.assert_array_equal(axes[i].lines[0].get_ydata(), fl.u[:, i])


def test_slack_and_ground_effect_true_dotted_estimate_solid(asmc):
    ax = F.slack(asmc).axes[0]
    true, est = ax.lines[0], ax.lines[1]
    assert true.get_linestyle() == ":" and est.get_linestyle() == "-"
    np.testing.assert_array_equal(true.get_ydata(), asmc.derived["u5"])
    np.testing.assert_array_equal(est.get_ydata(), asmc.internal("u5_hat"))
    ax = F.ground_effect(asmc).axes[0]
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), asmc.derived["g_r"])
    np.testing.assert_array_equal(ax.lines[1].get_ydata(), asmc.internal("g_r_hat"))


def test_chattering_input_gets_its_moving_mean(asmc_noise):
    ax = F.inputs(asmc_noise).axes[0]
    raw, mean = ax.lines[0], ax.lines[1]
    np.testing.assert_array_equal(raw.get_ydata(), asmc_noise.u[:, 0])
    np.testing.assert_allclose(mean.get_ydata(), F.moving_mean(asmc_noise.t, asmc_noise.u[:, 0]))
    assert abs(np.mean(mean.get_ydata()) - np.mean(asmc_noise.u[:, 0])) < 0.5


def test_moving_mean_is_exact_on_polynomials_of_degree_one():
    t = np.arange(0.0, 2.0, 0.001)
    np.testing.assert_allclose(F.moving_mean(t, np.full_like(t, 3.0)), 3.0)
    y = 2.0 * t - 1.0
    inner = slice(200, -200)       # away from the shrinking ends the centred mean is exact
    np.testing.assert_allclose(F.moving_mean(t, y)[inner], y[inner], atol=1e-12)


def test_slack_refuses_fl(fl):
    with pytest.raises(ValueError, match="sliding-mode"):
        F.slack(fl)
    with pytest.raises(ValueError, match="sliding-mode"):
        F.ground_effect(fl)


def test_divergence_is_marked(fl_diverged):
    fig = F.states(fl_diverged)
    ax = fig.axes[0]
    vlines = [ln for ln in ax.lines if list(ln.get_xdata()) == [fl_diverged.t_end] * 2]
    assert vlines, "no vertical line at the divergence time"
    assert "diverged" in fig.get_suptitle()
    assert any("diverged" in t.get_text() for t in ax.texts)


# ---------------------------------------------------------------- paper figures

def test_paper_figure_names():
    assert F.paper_figure_name(4) == "fig04_fl_states"
    names = [F.paper_figure_name(n) for n in range(3, 14)]
    assert len(set(names)) == 11 and all(n.startswith(f"fig{k:02d}_")
                                         for n, k in zip(names, range(3, 14)))
    for bad in (2, 14, "x"):
        with pytest.raises(ValueError):
            F.paper_figure_name(bad)


def test_paper_figure_writes_named_file(fl, asmc, asmc_noise, tmp_path):
    (p,) = F.paper_figure(4, fl, tmp_path)
    assert p == tmp_path / "fig04_fl_states.png"
    _valid_png(p)
    (p,) = F.paper_figure(13, asmc, tmp_path, second=asmc_noise)
    assert p.name == "fig13_ground_effect.png"
    ax = F.paper_figure_build(13, asmc, second=asmc_noise).axes[0]
    assert len(ax.lines) == 4            # true and estimate for each run
    paths = F.paper_figure(5, fl, tmp_path / "five.svg")
    assert paths == [tmp_path / "five.svg"] and paths[0].read_text().lstrip().startswith("<?xml")
    with pytest.raises(ValueError):
        F.paper_figure(4, fl, tmp_path, second=asmc)


def test_save_figure_png_and_svg(fl, tmp_path):
    paths = F.save_figure(F.inputs(fl), tmp_path / "sub" / "inputs.png")
    assert [p.name for p in paths] == ["inputs.png", "inputs.svg"]
    _valid_png(paths[0])
    assert "<svg" in paths[1].read_text()[:2000]
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["inputs.png", "inputs.svg"]


# ---------------------------------------------------------------- comparisons

def test_compare_runs_handles_a_diverged_run(fl, fl_diverged, tmp_path):
    fig = F.compare_runs({"corrected": fl, "as printed": fl_diverged}, signals=("z", "u1"),
                         path=tmp_path / "cmp", title="FL literal vs corrected")
    _valid_png(tmp_path / "cmp.png")
    ax = fig.axes[0]
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), fl.x[:, 2])
    short = ax.lines[1]
    assert len(short.get_xdata()) == len(fl_diverged.t) < len(fl.t)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("as printed (diverged at" in lab for lab in labels) and "desired" in labels
    assert ax.get_xlim()[1] == pytest.approx(fl.t[-1])


def test_compare_runs_signal_names(fl, asmc):
    t, y = F.signal(asmc, "position_error")
    np.testing.assert_allclose(y, np.linalg.norm(asmc.x[:, :3] - asmc.reference[:, :3], axis=1))
    t, y = F.signal(fl, "rms:u1")
    assert np.all(y >= 0)
    with pytest.raises(KeyError):
        F.signal(fl, "g_r_hat")
    fig = F.compare_runs({"fl": fl, "asmc": asmc}, signals=("g_r_hat",))
    assert len(fig.axes[0].lines) == 1       # FL has no estimate: left out of that panel
    with pytest.raises(ValueError):
        F.compare_runs({"fl": fl}, signals=("no_such_signal",))


# ---------------------------------------------------------------- animation

def test_rotation_gives_the_thrust_direction_of_eqs_5_to_7():
    rng = np.random.default_rng(7)
    for phi, theta, psi in rng.uniform(-1.2, 1.2, size=(20, 3)):
        R = rotation(phi, theta, psi)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta),
                                  math.sin(theta), math.cos(psi), math.sin(psi))
        np.testing.assert_allclose(R[:, 2], [cf * st * cp + sf * sp, cf * st * sp - sf * cp,
                                             cf * ct], atol=1e-12)
    b = body_points((1.0, 2.0, 3.0), 0.3, -0.2, 0.5, 1.5)
    np.testing.assert_allclose(np.linalg.norm(b[:4] - [1.0, 2.0, 3.0], axis=1), 1.5)
    np.testing.assert_allclose(body_points((0, 0, 0), 0, 0, 0, 1.0)[:4],
                               [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-15)


def test_frame_indices_subsample_and_end_on_the_last_row():
    idx = frame_indices(45001, frames=200)
    assert 150 <= len(idx) <= 300 and idx[0] == 0 and idx[-1] == 45000
    assert list(frame_indices(10, stride=4)) == [0, 4, 8, 9]


def test_animate_from_run_directory_and_result(asmc, tmp_path):
    asmc.save(tmp_path / "run")
    out = animate(tmp_path / "run", tmp_path / "flight.gif", frames=15, dpi=50)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames > 10
    out = animate(asmc, tmp_path / "from_result.gif", stride=250, dpi=50)
    with Image.open(out) as im:
        assert im.n_frames == len(frame_indices(len(asmc.t), stride=250)) > 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.gif", "from_result.gif", "run"]


def test_animate_rejects_a_directory_without_timeseries(tmp_path):
    with pytest.raises(RunDataError, match="timeseries.csv"):
        animate(tmp_path, tmp_path / "x.gif")
    (tmp_path / "timeseries.csv").write_text("t,x,y\n0,1,2\n")
    with pytest.raises(RunDataError, match="missing column"):
        animate(tmp_path, tmp_path / "x.gif")


@pytest.mark.parametrize("make", ["missing", "empty"])
def test_animate_cli_error_is_one_line_exit_2(tmp_path, make):
    d = tmp_path / "run"
    if make == "empty":
        d.mkdir()
    res = runner().invoke(cli, ["animate", str(d), "--out", str(tmp_path / "a.gif")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadctl: error: ") and str(d) in lines[0]
    assert "Traceback" not in res.output and not (tmp_path / "a.gif").exists()


def test_animate_cli_writes_gif(asmc, tmp_path):
    asmc.save(tmp_path / "run")
    res = runner().invoke(cli, ["animate", str(tmp_path / "run"), "--fps", "10",
                                "--stride", "200"])
    assert res.exit_code == 0, res.output
    with Image.open(tmp_path / "run" / "flight.gif") as im:
        assert im.n_frames > 10


def test_plots_leave_global_matplotlib_settings_alone(asmc, tmp_path):
    import matplotlib

    before = dict(matplotlib.rcParams)
    F.run_figures(asmc, tmp_path)
    F.compare_runs({"a": asmc}, signals=("z", "u1"))
    after = dict(matplotlib.rcParams)
    assert {k for k in before if before[k] != after[k]} == set()


# ---------------------------------------------------------------- issue #13: what the figures say

def test_inputs_draw_the_realised_input_and_the_command_when_they_differ():
    """With a 3 kg vehicle and the paper's 2.5 kg model the line is u_real, what the plant
    integrates, and the command is drawn dashed beside it."""
    r = quadctl.simulate(quadctl.load_scenario("paper-fl", {"plant.mass": 3.0,
                                                            "sim.duration": 3.0}))
    axes = F.inputs(r).axes
    np.testing.assert_array_equal(axes[0].lines[0].get_ydata(), r.u_real[:, 0])
    assert not np.array_equal(r.u_real[:, 0], r.u[:, 0])
    dashed = [ln for ln in axes[0].lines if ln.get_linestyle() == "--"
              and len(ln.get_ydata()) == len(r.t)]
    assert dashed and np.array_equal(dashed[0].get_ydata(), r.u[:, 0])
    # u2..u4 keep the paper's inertia: no command line there.
    assert not [ln for ln in axes[1].lines if ln.get_linestyle() == "--"
                and len(ln.get_ydata()) == len(r.t)]


def test_moving_mean_and_rms_panels_are_readable_next_to_a_high_gain_band():
    """extra04's lower panels: the moving mean and the moving rms of u1 - g, not the raw
    +-200 m/s^2 band of the high-gain SMC; the rms panel is logarithmic."""
    high = quadctl.simulate(quadctl.load_scenario("paper-smc-noise-highgain",
                                                  {"sim.duration": 3.0}))
    low = quadctl.simulate(quadctl.load_scenario("paper-asmc-noise", {"sim.duration": 3.0}))
    assert np.ptp(high.u_real[:, 0]) > 200.0
    fig = F.compare_runs({"smc": high, "asmc": low}, ("mean:u1_real", "rms:u1_real"),
                         logy=("rms:u1_real",), mean_window=1.0)
    mean_ax, rms_ax = fig.axes[0], fig.axes[1]
    lines = [ln for ln in mean_ax.lines if len(ln.get_ydata()) == len(high.t)]
    assert len(lines) == 2                                   # no faint raw copies
    np.testing.assert_allclose(lines[0].get_ydata(), F.moving_mean(high.t, high.u_real[:, 0],
                                                                   1.0))
    lo, hi = mean_ax.get_ylim()
    assert hi - lo < 0.25 * np.ptp(high.u_real[:, 0])
    assert rms_ax.get_yscale() == "log"
    rms_high = rms_ax.lines[0].get_ydata()
    rms_low = rms_ax.lines[1].get_ydata()
    assert np.median(rms_high) > 3.0 * np.median(rms_low)
    assert "mean" in mean_ax.get_ylabel() and "RMS" in rms_ax.get_ylabel()


def test_fig12_says_what_it_shows(asmc_noise):
    spec = F.PAPER_FIGURES[12]
    assert "never reach u1..u4" in spec.note and "hover" in spec.note
    fig = F.paper_figure_build(12, asmc_noise)
    assert spec.note.split()[0] in fig._suptitle.get_text()
    assert "finding F1" in fig._suptitle.get_text().replace("\n", " ")


# ---------------------------------------------------------------- issue #14: writing figures fast

def _pixels(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def _plain_savefig(fig, path):
    """What save_figure did before issue #14: savefig with the figure's layout engine."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from quadctl.plotting import style

    with style.context():
        FigureCanvasAgg(fig)
        fig.savefig(path, format="png", dpi=style.DPI)


@pytest.mark.parametrize("build", ["states", "inputs", "path_3d"])
def test_one_layout_gives_the_same_png_pixel_for_pixel(asmc_noise, tmp_path, build):
    """Laid out once for every format, the PNG is the one savefig's own two-pass layout draws,
    and the figure keeps its layout engine."""
    from quadctl.plotting import render

    fig = getattr(F, build)(asmc_noise)
    engine = fig.get_layout_engine()
    render.write_figure(fig, tmp_path / "once", ("png", "svg"))
    assert fig.get_layout_engine() is engine
    _plain_savefig(getattr(F, build)(asmc_noise), tmp_path / "plain.png")
    np.testing.assert_array_equal(_pixels(tmp_path / "once.png"), _pixels(tmp_path / "plain.png"))
    assert "<svg" in (tmp_path / "once.svg").read_text()[:2000]
    # Compressed at `render.PNG_COMPRESS_LEVEL`, not the default 6: the zlib header of its
    # first IDAT chunk (RFC 1950, FLEVEL = FLG >> 6) says 1 ("fast", levels 2-5) there.
    assert render.PNG_COMPRESS_LEVEL == 3
    assert _zlib_level(tmp_path / "once.png") == 1 and _zlib_level(tmp_path / "plain.png") == 2


def _zlib_level(path) -> int:
    """FLEVEL of the zlib stream of the first IDAT chunk of the PNG at `path`."""
    data = Path(path).read_bytes()
    at = data.index(b"IDAT") + 4
    cmf, flg = data[at], data[at + 1]
    assert cmf & 0x0F == 8 and (cmf * 256 + flg) % 31 == 0       # deflate, a valid header
    return flg >> 6


def test_a_batch_writes_the_figures_of_a_serial_run(asmc, fl, tmp_path):
    """Figures queued in a batch and written by forked workers are those written one by one;
    the paths are known when queued, the files exist when the batch ends."""
    from quadctl.plotting import render

    serial = F.run_figures(asmc, tmp_path / "serial")
    serial.append(F.paper_figure(4, fl, tmp_path / "serial"))
    with render.batch(workers=2) as b:
        paths = F.paper_figure(4, fl, tmp_path / "batch")
        assert F.compare_runs({"fl": fl}, ("z",), path=tmp_path / "batch" / "cmp") is None
        assert paths == [tmp_path / "batch" / "fig04_fl_states.png"] and not paths[0].exists()
        assert len(b.jobs) == 2
    assert paths[0].is_file() and (tmp_path / "batch" / "cmp.png").is_file()
    np.testing.assert_array_equal(_pixels(paths[0]), _pixels(serial[-1][0]))
    for p in serial[:-1]:       # run_figures opens its own batch: side by side, same pixels
        _valid_png(p)


def test_a_batch_raises_a_workers_error_and_writes_nothing_when_its_block_raises(fl, tmp_path):
    from quadctl.plotting import render

    with pytest.raises(ValueError, match="no run has the signal"):
        with render.batch(workers=2):
            F.paper_figure(3, fl, tmp_path / "a")
            F.compare_runs({"fl": fl}, ("no_such_signal",), path=tmp_path / "a" / "bad")
    assert not list(tmp_path.rglob("*.part"))
    with pytest.raises(KeyError):
        with render.batch(workers=2):
            F.paper_figure(3, fl, tmp_path / "b")
            raise KeyError("stop")
    assert not (tmp_path / "b").exists()


def test_an_unchanged_figure_is_copied_from_the_reuse_directory(fl, asmc, tmp_path, monkeypatch):
    """The PNG carries the hash of what it was drawn from; a later batch with reuse= copies
    the figures whose inputs, formats and code are unchanged and draws the others."""
    from quadctl.plotting import render

    with render.batch(workers=1, reuse=tmp_path / "nothing-there"):
        F.paper_figure(4, fl, tmp_path / "old", formats=("png", "svg"))
        F.compare_runs({"fl": fl}, ("z",), path=tmp_path / "old" / "cmp", formats=("png",))
    key = render.png_key(tmp_path / "old" / "fig04_fl_states.png")
    assert key == render.figure_key("paper_figure", 4, fl, None, ("png", "svg"))
    built = []
    real = F.paper_figure_build
    monkeypatch.setattr(F, "paper_figure_build", lambda *a, **k: built.append(a) or real(*a, **k))
    with render.batch(workers=1, reuse=tmp_path / "old"):
        F.paper_figure(4, fl, tmp_path / "new", formats=("png", "svg"))       # unchanged
        F.paper_figure(7, asmc, tmp_path / "new", formats=("png", "svg"))     # not there
        F.compare_runs({"fl": fl}, ("x",), path=tmp_path / "new" / "cmp", formats=("png",))
    assert [a[0] for a in built] == [7]
    for name in ("fig04_fl_states.png", "fig04_fl_states.svg"):
        assert (tmp_path / "new" / name).read_bytes() == (tmp_path / "old" / name).read_bytes()
    assert render.png_key(tmp_path / "new" / "cmp.png") != render.png_key(tmp_path / "old" /
                                                                            "cmp.png")
    # Another run, or a changed array of the same run, is another key.
    other = quadctl.simulate(quadctl.load_scenario("paper-fl", overrides={"sim.duration": 2.0}))
    assert render.figure_key("paper_figure", 4, other, None, ("png",)) != \
        render.figure_key("paper_figure", 4, fl, None, ("png",))
    assert render.result_digest(other) != render.result_digest(fl)


def _in_a_fresh_process(request) -> bool:
    """Forking needs a process with one thread; one that has others (Dask's offload thread,
    which test_dask leaves for the life of the process) runs the figures one after the other
    instead, by design. Then the test is run again in a new interpreter, and passes or fails
    there; returns whether it was."""
    import os
    import subprocess
    import sys
    import threading

    if threading.active_count() == 1:
        return False
    # "-n 0": in this process, not in workers of pytest-xdist (pyproject's addopts).
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "-n", "0", f"{__file__}::{request.node.name}"],
                       capture_output=True, text=True, env=dict(os.environ), timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    return True


def test_a_painter_process_runs_the_call_it_is_sent_and_raises_its_error(request):
    if _in_a_fresh_process(request):
        return
    from quadctl.plotting.render import Painter

    with Painter.start(("quadctl.plotting.figures",)) as p:
        p.send("quadctl.plotting.figures:paper_figure_name", 4)
        assert p.result() == "fig04_fl_states"
    with Painter.start() as p:
        p.send("quadctl.plotting.figures:paper_figure_name", 99)
        with pytest.raises(ValueError, match="numbered 3-13"):
            p.result()


def _nap(x):
    import time

    time.sleep(0.2)
    return x * x


def _die_at_3(x):
    import os
    import signal

    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def test_fork_map_keeps_order_and_leaves_no_worker_behind(request):
    """In order; a worker killed is an error, not a hang; Ctrl-C stops every worker."""
    if _in_a_fresh_process(request):
        return
    import multiprocessing
    import signal
    import threading

    from quadctl.plotting import render
    from quadctl.plotting.render import fork_map

    assert threading.active_count() == 1, (
        f"a thread runs: fork_map would not fork ({[t.name for t in threading.enumerate()]})")
    forked = []
    real = render._forked

    def counted(*args):
        forked.append(1)
        return real(*args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(render, "_forked", counted)
        assert list(fork_map(_nap, range(6), workers=2)) == [x * x for x in range(6)]
        assert multiprocessing.active_children() == []
        with pytest.raises(RuntimeError, match="worker process died"):   # not a hang
            list(fork_map(_die_at_3, range(6), workers=2))
        assert multiprocessing.active_children() == []

        def interrupt(signum, frame):
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGALRM, interrupt)     # no thread: fork stays safe
        signal.setitimer(signal.ITIMER_REAL, 0.5)
        try:
            with pytest.raises(KeyboardInterrupt):
                list(fork_map(_nap, range(40), workers=2))
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        assert multiprocessing.active_children() == []
    assert forked == [1, 1, 1]


def _arrays(i):
    import numpy as np

    rng = np.random.default_rng(i)
    return {"i": i, "small": np.arange(3.0), "mask": rng.random(70_001) < 0.5,
            "x": rng.standard_normal((40_000, 3)), "f": np.asfortranarray(rng.random((300, 70))),
            "empty": np.zeros((0, 12))}


def _same_arrays(a, b):
    import numpy as np

    assert a.keys() == b.keys() and a["i"] == b["i"]
    for k in a:
        if k != "i":
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape
            assert np.array_equal(a[k], b[k])


def test_pack_sends_large_buffers_through_a_file_and_unpack_maps_it(tmp_path, monkeypatch):
    """The results of fork_map's workers: large buffers out of the pickle, into one spool
    file; mapped back aligned, writable and private, and the file removed."""
    from quadctl.plotting import render

    monkeypatch.setattr(render, "_SPOOL", str(tmp_path))
    value = _arrays(7)
    data, path, spans = render._pack(value, 0)
    assert path is not None and len(spans) == 3          # mask, x, f; not small nor empty
    assert len(data) < 4096                              # the arrays' data is not in the pickle
    back = render._unpack((data, path, spans))
    assert not (tmp_path / "0").exists() and list(tmp_path.iterdir()) == []
    _same_arrays(back, value)
    for k in ("mask", "x", "f"):
        assert back[k].flags.writeable and back[k].flags.aligned
    assert back["f"].flags.f_contiguous
    back["x"][0, 0] = 123.0                              # private: the source is untouched
    assert value["x"][0, 0] != 123.0
    small = render._pack({"a": 1}, 1)
    assert small[1] is None and render._unpack(small) == {"a": 1}
    # A spool that cannot be written (full, or gone): the value goes in the pickle instead.
    monkeypatch.setattr(render, "_SPOOL", str(tmp_path / "missing"))
    data, path, spans = render._pack(value, 2)
    assert path is None and len(data) > value["x"].nbytes
    _same_arrays(render._unpack((data, path, spans)), value)


def test_fork_map_returns_arrays_intact_and_calls_meanwhile_once(request):
    if _in_a_fresh_process(request):
        return
    import multiprocessing
    import os

    from quadctl.plotting import render
    from quadctl.plotting.render import fork_map

    calls = []
    out = fork_map(_arrays, range(5), workers=2, meanwhile=lambda: calls.append(os.getpid()))
    got = list(out)
    assert calls == [os.getpid()]
    for i, g in enumerate(got):
        _same_arrays(g, _arrays(i))
    assert not os.path.exists(render._SPOOL)             # the spool directory is removed
    assert multiprocessing.active_children() == []
    calls.clear()
    assert list(fork_map(_nap, [3], meanwhile=lambda: calls.append(1))) == [9]   # no fork
    assert calls == [1]


@pytest.mark.parametrize("runs", [40, 200_000])
def test_sweep_histograms_fixed_grid_keeps_every_label_inside_and_apart(runs):
    """`histograms` places its panels by fixed margins (no layout engine): each panel with its
    tick labels and axis labels lies inside the figure and touches no other, with 1-digit and
    5-digit run counts on the y axes."""
    import pandas as pd
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from quadctl.plotting.sweep_figures import KEY_METRICS, histograms

    rng = np.random.default_rng(0)
    table = pd.DataFrame({k: rng.normal(0.05, 0.005, runs) for k, _ in KEY_METRICS})
    table["status"] = "completed"
    fig = histograms(table)
    assert fig.get_layout_engine() is None
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    boxes = [ax.get_tightbbox(renderer) for ax in fig.axes]
    assert len(boxes) == 9
    assert max(int(t.get_text().replace("−", "-") or 0) for ax in fig.axes
               for t in ax.get_yticklabels()) >= (1 if runs < 100 else 10_000)
    for b in boxes:
        assert b.x0 >= 0 and b.y0 >= 0 and b.x1 <= W and b.y1 <= H, b
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert a.x1 <= b.x0 or b.x1 <= a.x0 or a.y1 <= b.y0 or b.y1 <= a.y0, (a, b)
    title = fig._suptitle.get_window_extent(renderer)
    assert title.y1 <= H and all(title.y0 >= b.y1 for b in boxes)
