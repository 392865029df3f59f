"""The result of one run: time series, status, seed, scenario, metrics; saving and tables."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from quadctl.plant.mixer import inputs_to_forces
from quadctl.plant.model import INPUT_NAMES, STATE_NAMES
from quadctl.plant.model import ground_effect_array

REF_COLUMNS = ("x_d", "y_d", "z_d", "psi_d", "dx_d", "dy_d", "dz_d")
_REF_INDEX = (0, 1, 2, 15, 3, 4, 5)
MEAS_COLUMNS = tuple(f"{n}_m" for n in STATE_NAMES)
FORCE_COLUMNS = ("F1", "F2", "F3", "F4")
REAL_INPUT_COLUMNS = ("u1_real", "u2_real", "u3_real", "u4_real")


@dataclass(frozen=True, eq=False)
class Result:
    """One simulated run.

    Attributes
    ----------
    scenario : Scenario
        The validated scenario that was run.
    seed : int
        Seed of the run's random generator.
    status_code : int
        0 completed; otherwise the kernel's divergence code (see `reason`).
    t : ndarray (n,)
        Control-step times [s]; row k holds values at t[k].
    x : ndarray (n, 12)
        True state [x, y, z, phi, theta, psi, dx, dy, dz, dphi, dtheta, dpsi] at t (SI, rad).
    reference : ndarray (n, 18)
        p_d, p_d', p_d'', p_d''', p_d'''' (3 each), psi_d, psi_d', psi_d''.
    measurement : ndarray (n, 12)
        Measured configuration (with noise) and the estimated rates the controller saw.
    u : ndarray (n, 4)
        Input [u1, u2, u3, u4] applied from t[k] until t[k+1], as commanded: in the units of the
        controller's nominal model (eq. 4 with the model's m, J). `u_real` is what the true
        vehicle receives.
    internals : ndarray (n, m)
        The controller's internals, named by `internal_names`.
    kernel_metrics : ndarray
        The kernel's online accumulators (see `quadctl.analysis.metrics`).
    extra : ndarray (n, k) or None
        The plant's extra columns (`extra_names`): for the rigid body the quaternion, body
        rates, rotor speeds and their commands, and the wind.
    """

    scenario: object
    seed: int
    status_code: int
    t: np.ndarray
    x: np.ndarray
    reference: np.ndarray
    measurement: np.ndarray
    u: np.ndarray
    internals: np.ndarray
    kernel_metrics: np.ndarray = field(repr=False)
    extra: np.ndarray | None = field(default=None, repr=False)

    @property
    def status(self) -> str:
        """"completed" or "diverged"."""
        return "completed" if self.status_code == 0 else "diverged"

    @property
    def reason(self) -> str:
        from quadctl.sim.kernel import REASONS

        return REASONS[self.status_code]

    @property
    def t_end(self) -> float:
        """Time of the last row, or the time at which divergence was detected [s]."""
        from quadctl.sim.kernel import M_T_END

        return float(self.kernel_metrics[M_T_END])

    @property
    def controller(self) -> str:
        return self.scenario.controller.name

    @property
    def internal_names(self) -> tuple:
        return tuple(self.scenario.controller.internals)

    def internal(self, name: str) -> np.ndarray:
        """One controller internal by name (e.g. "g_r_hat", "s3", "u1_dot")."""
        return self.internals[:, self.internal_names.index(name)]

    @cached_property
    def u_real(self) -> np.ndarray:
        """The input the true vehicle realises, (n, 4), in its own normalisation: for the
        paper's plant u1 = (m_model/m) u1_command, u2 = (J1_model/J1) u2_command, ..., exactly as
        the plant applies it (eqs. 5-10 read u_real: z'' = u1_real cos(phi) cos(theta) - g +
        g_r). It is the plant's own `realised` function (the one the kernel's input metrics
        use) applied to the recorded rows, so it equals `u`, bit for bit, when the model is the
        vehicle. The input metrics (u1_rms_minus_g, tv_u2, tv_u3) are of this input."""
        if not len(self.t):
            return np.zeros_like(self.u)
        return np.column_stack(self._realised(self.u.T)).astype(float, copy=False)

    @cached_property
    def input_scales(self) -> np.ndarray:
        """The realised input of a unit command (1, 1, 1, 1): model/true mass and inertias
        (m_model/m, J1_model/J1, ...) for the paper's plant, all 1.0 when the controller's
        model is the vehicle (`quadctl.plant.params.input_scales`)."""
        return np.array(self._realised(np.ones(4)), dtype=float)

    def _realised(self, u):
        import inspect

        plant = self.scenario.plant
        f = inspect.getattr_static(type(plant), "realised", None)
        p = plant.to_array(self.scenario.model)
        if f is None:                     # a plant without the hook realises the command
            return tuple(u[i] for i in range(4))
        f = getattr(f, "py_func", f)      # the compiled function's Python source: same IEEE ops
        return f(u, np.zeros(4), p)

    @cached_property
    def derived(self) -> dict:
        """Signals computed from the record: true ground effect g_r at the true z, rotor forces
        F1..F4 by the mixer (inverse of eq. 4), the realised input u1_real..u4_real, and for
        sliding mode the true slack inputs u5, u6."""
        p = self.scenario.plant
        z = self.x[:, 2]
        gr = ground_effect_array(z, p.A, p.z_cg, p.z0) if p.ground_effect \
            else np.zeros_like(z)
        out = {"g_r": gr}
        if p.kind == "rigid-body":
            # Rotor thrusts k_eta w^2 of the rotor speeds.
            F = p.k_eta * self.extra[:, 7:11] ** 2
        else:
            # The rotors realise u through the controller's nominal model (mass, inertia).
            F = inputs_to_forces(self.u, p.nominal(self.scenario.model))
        for i, name in enumerate(FORCE_COLUMNS):
            out[name] = F[:, i]
        for i, name in enumerate(REAL_INPUT_COLUMNS):
            out[name] = self.u_real[:, i]
        if "r1" in self.internal_names:
            from quadctl.analysis.metrics import slack_values

            u5, u6 = slack_values(self.x, self.u[:, 0], self.internal("r1"), self.internal("r2"))
            out["u5"] = u5
            out["u6"] = u6
        return out

    @cached_property
    def metrics(self) -> dict:
        """Summary metrics (see README, "summary.json")."""
        from quadctl.analysis.metrics import summary_metrics

        n = len(self.t)
        last = slice(n - 1, n) if n else slice(0, 0)
        fx = self.x[last][0] if n else np.full(12, np.nan)
        fu = self.u[last][0] if n else np.full(4, np.nan)
        fi = self.internals[last][0] if n else np.full(len(self.internal_names), np.nan)
        return summary_metrics(self.kernel_metrics, self.scenario.controller, fx, fu, fi)

    def columns(self) -> dict:
        """All time-series columns, in the order of timeseries.csv."""
        cols = {"t": self.t}
        for i, n in enumerate(STATE_NAMES):
            cols[n] = self.x[:, i]
        for n, i in zip(REF_COLUMNS, _REF_INDEX):
            cols[n] = self.reference[:, i]
        for i, n in enumerate(MEAS_COLUMNS):
            cols[n] = self.measurement[:, i]
        for i, n in enumerate(INPUT_NAMES):
            cols[n] = self.u[:, i]
        for n in REAL_INPUT_COLUMNS:
            cols[n] = self.derived[n]
        for n in FORCE_COLUMNS + ("g_r",):
            cols[n] = self.derived[n]
        for i, n in enumerate(self.internal_names):
            cols[n] = self.internals[:, i]
        for n in ("u5", "u6"):
            if n in self.derived:
                cols[n] = self.derived[n]
        for i, n in enumerate(self.extra_names):
            cols[n] = self.extra[:, i]
        return cols

    @property
    def extra_names(self) -> tuple:
        """Names of the plant's extra columns (empty for the paper's plant)."""
        return tuple(self.scenario.plant.extra_names) if self.extra is not None else ()

    def to_dataframe(self):
        """The time series as a pandas DataFrame (columns as in timeseries.csv)."""
        import pandas as pd

        return pd.DataFrame(self.columns())

    def summary(self, overrides: dict | None = None) -> dict:
        """The content of summary.json; `overrides` (dotted key to value, as given to
        `load_scenario` or ``--set``) are recorded under "overrides" as TOML literals."""
        out = summary_dict(self.scenario.name, self.controller, self.seed, self.status,
                           self.reason, self.t_end, self.metrics)
        if overrides is not None:
            from quadctl.experiments.vary import toml_literal

            out["overrides"] = {k: toml_literal(v) for k, v in overrides.items()}
        return out

    def save(self, directory, *, figures: bool = False, format: str = "csv",
             overrides: dict | None = None) -> Path:
        """Write timeseries.csv (or timeseries.parquet), summary.json and scenario.json (and
        figures) into `directory`.

        Everything is written into a temporary directory beside it first and then moved in
        (`quadctl.experiments.outputs.replace_run_directory`), so an interrupted save leaves the
        directory as it was; files of an earlier run that this one does not write (its figures,
        the other format) are removed. `format` is "csv" (the default, the public contract) or
        "parquet" (needs pyarrow; the same columns, float64). `overrides` are recorded in
        summary.json.
        """
        from quadctl.experiments.outputs import replace_run_directory

        if format not in ("csv", "parquet"):
            raise ValueError(f"format = {format!r}: 'csv' or 'parquet'")

        def write(d: Path) -> None:
            cols = self.columns()
            if format == "parquet":
                import pandas as pd

                pd.DataFrame(cols).to_parquet(d / "timeseries.parquet", index=False)
            else:
                header = ",".join(cols)
                data = np.column_stack(list(cols.values())) if len(self.t) else \
                    np.zeros((0, len(cols)))
                with open(d / "timeseries.csv", "wb") as f:
                    np.savetxt(f, data, delimiter=",", header=header, comments="", fmt="%.10g")
            (d / "scenario.json").write_bytes(self.scenario.model_dump_json(indent=2).encode())
            if figures:
                from quadctl.plotting.figures import run_figures

                run_figures(self, d)
            (d / "summary.json").write_bytes(
                json.dumps(self.summary(overrides), indent=2).encode())

        return replace_run_directory(directory, write)


def _atomic(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as f:
        write(f)
    tmp.replace(path)


def summary_dict(scenario: str, controller: str, seed: int, status: str, reason: str,
                 t_end: float, metrics: dict) -> dict:
    """summary.json's content without overrides (`Result.summary`, `BatchResult.summary`)."""
    return {
        "scenario": scenario,
        "controller": controller,
        "seed": seed,
        "status": status,
        "reason": reason,
        "t_end": t_end,
        "metrics": {k: (None if math.isnan(v) else v) for k, v in metrics.items()},
        "quadctl_version": _version(),
    }


def _version() -> str:
    from quadctl import __version__

    return __version__
