"""One plotting style for every quadctl figure: fonts, grid, line styles, colours and units.

The style is applied with `context()` (a `matplotlib.rc_context`) around figure creation and
saving, so importing quadctl never changes the user's global matplotlib settings. Figures are
built as `matplotlib.figure.Figure` objects, never through pyplot's global state.

Line conventions follow the captions of Lee, Kim & Sastry (2009), Figs. 4 and 12-13:
the vehicle's state and an estimate are solid, the desired value and a true value are dotted.
"""

from __future__ import annotations

import contextlib

DPI = 120
"""Resolution of PNG output [dots per inch]."""

RC = {
    "font.size": 9.5,
    "axes.titlesize": 10,
    "axes.labelsize": 9.5,
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "legend.fontsize": 8,
    "legend.framealpha": 0.85,
    "figure.titlesize": 11.5,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.2,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.dpi": DPI,
    "figure.dpi": DPI,
    "path.simplify": True,
    "path.simplify_threshold": 0.5,
    "svg.fonttype": "none",
}

# Line styles by role.
VEHICLE = {"color": "tab:blue", "linestyle": "-", "linewidth": 1.25}
DESIRED = {"color": "black", "linestyle": ":", "linewidth": 1.6}
ESTIMATE = {"color": "tab:blue", "linestyle": "-", "linewidth": 1.3}
TRUE = {"color": "black", "linestyle": ":", "linewidth": 1.6}
DIVERGED = {"color": "tab:red", "linestyle": "--", "linewidth": 1.0}
# Colours of overlaid runs in comparison figures (desired stays black).
RUN_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
              "tab:pink", "tab:olive", "tab:cyan", "tab:gray")

TIME_LABEL = "time t [s]"

# Axis labels (with units) of the signals a Result carries. The inputs' units follow eq. (4):
# u1 = sum F_i / m, u2 = (F2 - F4) / J1, u3 = (F3 - F1) / J2, u4 = rho (F1 - F2 + F3 - F4) / J3.
LABELS = {
    "x": "x [m]", "y": "y [m]", "z": "z [m]",
    "phi": "roll φ [deg]", "theta": "pitch θ [deg]", "psi": "yaw ψ [deg]",
    "dx": "ẋ [m/s]", "dy": "ẏ [m/s]", "dz": "ż [m/s]",
    "dphi": "φ̇ [deg/s]", "dtheta": "θ̇ [deg/s]", "dpsi": "ψ̇ [deg/s]",
    "u1": "u1 [m/s²]", "u2": "u2 [N/(kg·m²)]", "u3": "u3 [N/(kg·m²)]", "u4": "u4 [rad/s²]",
    "F1": "F1 [N]", "F2": "F2 [N]", "F3": "F3 [N]", "F4": "F4 [N]",
    "g_r": "g_r [m/s²]", "g_r_hat": "ĝ_r [m/s²]",
    "u5": "u5 [m/s²]", "u6": "u6 [m/s²]", "u5_hat": "û5 [m/s²]", "u6_hat": "û6 [m/s²]",
    "phi_d": "φ_d [deg]", "theta_d": "θ_d [deg]", "phi_c": "φ_c [deg]", "theta_c": "θ_c [deg]",
    "dphi_d": "φ̇_d [deg/s]", "dtheta_d": "θ̇_d [deg/s]",
    "position_error": "position error ‖p − p_d‖ [m]",
    "tilt": "tilt max(|φ|, |θ|) [deg]",
}

# Signals stored in radians (or rad/s) that are plotted in degrees.
ANGLES = frozenset({"phi", "theta", "psi", "dphi", "dtheta", "dpsi", "phi_d", "theta_d",
                    "phi_c", "theta_c", "dphi_d", "dtheta_d", "psi_d", "tilt"})


def label(name: str) -> str:
    """Axis label with unit for the signal `name` (the bare name if its unit is unknown)."""
    if name.startswith("rms:"):
        base = name[4:]
        unit = LABELS.get(base, base).partition(" [")[2]
        dev = f"{base} − g" if base == "u1" else base
        return f"moving RMS of {dev}" + (f" [{unit}" if unit else "")
    return LABELS.get(name, name)


@contextlib.contextmanager
def context():
    """Apply the quadctl style for the duration of a `with` block (Agg-safe, no global change)."""
    import matplotlib

    with matplotlib.rc_context(RC):
        yield
