"""3-D animation of a run: the vehicle's body frame with its four arms, its trail, the reference.

The attitude is drawn with the rotation R = Rz(psi) Ry(theta) Rx(phi) (ZYX roll-pitch-yaw), the
body-to-inertial matrix whose third column R e3 gives the thrust direction of eqs. (5)-(7) of
Lee, Kim & Sastry (2009). The arms end at (+-l, 0, 0) and (0, +-l, 0) in the body frame, rotors
(1, 3) on the body x axis and (2, 4) on the body y axis (Fig. 2).

The GIF is written by matplotlib's PillowWriter (Pillow, a dependency of matplotlib; no ffmpeg),
to a temporary name first and then renamed; an output name that does not end in .gif is refused
(PillowWriter would write an animated GIF or PNG under any name). Like the figures, the animation
only reads a run: a `Result`, or a run directory written by `quadctl simulate` (its
timeseries.csv or timeseries.parquet, and for the arm length, waypoints and name its
scenario.json and summary.json when present).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadctl.plotting import style

FORMATS = (".gif",)      # what PillowWriter writes here; any other suffix is refused
REQUIRED_COLUMNS = ("t", "x", "y", "z", "phi", "theta", "psi")
REFERENCE_COLUMNS = ("x_d", "y_d", "z_d")


class RunDataError(ValueError):
    """A run directory that cannot be animated (no timeseries.csv, missing columns)."""


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-inertial rotation R = Rz(psi) Ry(theta) Rx(phi) (ZYX roll-pitch-yaw) [rad].

    Its third column is the thrust direction of eqs. (5)-(7):
    (cos phi sin theta cos psi + sin phi sin psi, cos phi sin theta sin psi - sin phi cos psi,
    cos phi cos theta).
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def body_points(position, phi, theta, psi, arm_length) -> np.ndarray:
    """Inertial coordinates (5, 3) of the rotor hubs 1-4, at body (l, 0, 0), (0, l, 0),
    (-l, 0, 0), (0, -l, 0), and of the tip of the body z axis (0, 0, l/2)."""
    l = float(arm_length)
    body = np.array([[l, 0, 0], [0, l, 0], [-l, 0, 0], [0, -l, 0], [0, 0, 0.5 * l]])
    return np.asarray(position, float)[None, :] + body @ rotation(phi, theta, psi).T


@dataclass(frozen=True)
class _Run:
    name: str
    status: str
    t: np.ndarray
    pose: np.ndarray         # (n, 6): x, y, z, phi, theta, psi
    reference: np.ndarray | None   # (n, 3)
    arm_length: float
    points: np.ndarray       # (k, 3) start and waypoints, may be empty


def load_run(run) -> _Run:
    """What the animation needs from a `Result` or a run directory (raises RunDataError)."""
    if hasattr(run, "x") and hasattr(run, "scenario"):
        sc = run.scenario
        mission = sc.mission
        pts = np.vstack([np.asarray(mission.start, float)[None, :],
                         np.asarray(mission.waypoints, float).reshape(-1, 3)])
        return _Run(sc.name, run.status, np.asarray(run.t), np.asarray(run.x[:, 0:6]),
                    np.asarray(run.reference[:, 0:3]), float(sc.plant.l), pts)
    d = Path(run)
    if not d.is_dir():
        raise RunDataError(f"{d}: no such run directory")
    csv = d / "timeseries.csv"
    parquet = d / "timeseries.parquet"
    if not csv.is_file() and not parquet.is_file():
        raise RunDataError(f"{d}: no timeseries.csv or timeseries.parquet in this directory "
                           "(write a run with `quadctl simulate`)")
    import pandas as pd

    if csv.is_file():
        source = csv

        def read(columns=None, header_only=False):
            return pd.read_csv(csv, nrows=0 if header_only else None, usecols=columns)
    else:
        source = parquet

        def read(columns=None, header_only=False):
            if header_only:
                import pyarrow.parquet as pq

                return pd.DataFrame(columns=pq.read_schema(parquet).names)
            return pd.read_parquet(parquet, columns=columns)
    try:
        header = read(header_only=True).columns
    except Exception as exc:   # empty or unreadable file, or no pyarrow for a parquet run
        raise RunDataError(f"{source}: cannot read ({type(exc).__name__}: {exc})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise RunDataError(f"{source}: missing column(s) {', '.join(missing)}")
    has_ref = all(c in header for c in REFERENCE_COLUMNS)
    cols = list(REQUIRED_COLUMNS) + (list(REFERENCE_COLUMNS) if has_ref else [])
    try:
        df = read(cols)[cols]
    except Exception as exc:
        raise RunDataError(f"{source}: cannot read ({type(exc).__name__}: {exc})") from None
    if len(df) == 0:
        raise RunDataError(f"{source}: no rows")
    a = df.to_numpy(dtype=float)
    name, status, arm, pts = d.name, "", 1.0, np.zeros((0, 3))
    scen = _read_json(d / "scenario.json")
    if scen:
        name = scen.get("name", name)
        arm = float(scen.get("plant", {}).get("l", arm))
        m = scen.get("mission", {})
        if "start" in m and "waypoints" in m:
            pts = np.vstack([np.asarray(m["start"], float)[None, :],
                             np.asarray(m["waypoints"], float).reshape(-1, 3)])
    summ = _read_json(d / "summary.json")
    if summ:
        status = summ.get("status", "")
    return _Run(name, status, a[:, 0], a[:, 1:7], a[:, 7:10] if has_ref else None, arm, pts)


def frame_indices(n: int, *, frames: int = 200, stride: int | None = None) -> np.ndarray:
    """Rows shown as frames: every `stride`-th row (default: about `frames` rows), always
    ending with the last row."""
    if n <= 0:
        return np.zeros(0, dtype=int)
    if stride is None:
        stride = max(1, math.ceil(n / max(int(frames), 1)))
    idx = np.arange(0, n, int(stride))
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def animate(run, out="flight.gif", *, fps: int = 16, stride: int | None = None,
            frames: int = 160, body_scale: float | None = None, dpi: int = 90) -> Path:
    """Write a 3-D animation (GIF) of a run.

    Parameters
    ----------
    run : Result or str or Path
        A result, or a run directory with timeseries.csv or timeseries.parquet (columns t, x,
        y, z, phi, theta, psi and, if present, x_d, y_d, z_d) as written by `quadctl simulate`.
    out : str or Path
        Output file, ending in ".gif" (`FORMATS`; anything else is refused).
    fps : int
        Frames per second of the animation.
    stride : int, optional
        Show every `stride`-th row; by default chosen to give about `frames` frames.
    frames : int
        Target number of frames when `stride` is not given (150-300 keeps it quick).
    body_scale : float, optional
        The body is drawn `body_scale` times its true size (arm length l from the scenario).
        By default it is enlarged, if needed, so that an arm spans 10 % of the scene; the title
        says by how much.
    dpi : int
        Resolution of the frames.

    Returns
    -------
    Path
        The file written.
    """
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"out = '{out}': the animation is written as GIF; give a file ending in "
                         f"{', '.join(FORMATS)}")
    data = load_run(run)
    if fps <= 0:
        raise ValueError("fps must be positive")
    out.parent.mkdir(parents=True, exist_ok=True)
    idx = frame_indices(len(data.t), frames=frames, stride=stride)
    p = data.pose[:, 0:3]
    pts = [p[np.all(np.isfinite(p), axis=1)], data.points]
    if data.reference is not None:
        pts.append(data.reference)
    allp = np.vstack([q for q in pts if len(q)])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    extent = float(max(np.max(hi - lo), 1.0))
    if body_scale is None:
        body_scale = max(1.0, 0.10 * extent / data.arm_length)
    arm = data.arm_length * body_scale
    pad = 0.04 * extent + arm
    floor = min(float(lo[2]), 0.0)
    lo, hi = lo - pad, hi + pad
    lo[2] = floor - 0.5 * arm
    # The trail is drawn from a finer, but still subsampled, set of rows (speed).
    fine = frame_indices(len(data.t), frames=5 * max(len(idx), 1))

    with style.context():
        # matplotlib is imported when a figure is made, not with the package.
        from matplotlib.animation import PillowWriter
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator
        from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

        fig = Figure(figsize=(6.4, 5.6))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(projection="3d")
        fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.92)
        if data.reference is not None:
            ax.plot(*data.reference.T, label="desired", **style.DESIRED)
        if len(data.points):
            ax.scatter(*data.points.T, marker="s", s=30, color="tab:orange", depthshade=False,
                       label="start, waypoints")
        trail, = ax.plot([], [], [], label="vehicle", **style.VEHICLE)
        shadow, = ax.plot([], [], [], color="0.55", linewidth=0.8, alpha=0.6)
        front, = ax.plot([], [], [], color="tab:red", linewidth=2.4, solid_capstyle="round",
                         label="body (red arm: rotor 1, +x body)")
        side, = ax.plot([], [], [], color="black", linewidth=2.4, solid_capstyle="round")
        mast, = ax.plot([], [], [], color="tab:green", linewidth=1.5)
        rotors, = ax.plot([], [], [], linestyle="none", marker="o", markersize=4,
                          markerfacecolor="white", markeredgecolor="black")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ext = hi - lo
        ax.set_box_aspect(np.maximum(ext, 0.5 * ext.max()))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.zaxis.set_rotate_label(False)
        ax.set_zlabel("z [m]", rotation=90)
        ax.view_init(elev=22, azim=-120)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):   # fewer tick labels: faster frames
            axis.set_major_locator(MaxNLocator(5))
        ax.legend(loc="upper right", fontsize=7)
        scale_note = f", body ×{body_scale:.1f}" if body_scale > 1.05 else ""
        status = f" · {data.status}" if data.status else ""
        fig.suptitle(f"{data.name}{status}{scale_note}", fontsize=10)
        clock = fig.text(0.02, 0.015, "", fontsize=8.5, family="monospace")

        writer = PillowWriter(fps=int(fps))
        tmp = out.with_name("." + out.stem + ".part" + out.suffix)
        try:
            with writer.saving(fig, tmp, dpi):
                for i in idx:
                    x, y, z, phi, theta, psi = data.pose[i]
                    tr = np.append(fine[fine < i], i)
                    trail.set_data_3d(p[tr, 0], p[tr, 1], p[tr, 2])
                    shadow.set_data_3d(p[tr, 0], p[tr, 1], np.full(len(tr), floor))
                    if np.all(np.isfinite(data.pose[i])):
                        b = body_points((x, y, z), phi, theta, psi, arm)
                        front.set_data_3d(*np.stack([b[0], b[2]]).T)
                        side.set_data_3d(*np.stack([b[1], b[3]]).T)
                        mast.set_data_3d(*np.stack([(x, y, z), b[4]]).T)
                        rotors.set_data_3d(*b[:4].T)
                    clock.set_text(f"t = {data.t[i]:6.2f} s   roll {math.degrees(phi):6.1f}°  "
                                   f"pitch {math.degrees(theta):6.1f}°  "
                                   f"yaw {math.degrees(psi):6.1f}°")
                    writer.grab_frame()
            tmp.replace(out)
        finally:
            tmp.unlink(missing_ok=True)
    return out


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
