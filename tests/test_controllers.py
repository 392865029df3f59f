"""The controller interface: a user's controller flies every path (simulate, batch, sweep, Dask)
exactly like a built-in one, a plain Python twin of it flies the same trajectory, the measurement's
rotation matrix and body rates are those of eq. (1), and every interface error is one line."""

from __future__ import annotations

import math
import pickle
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

import quadctl
from quadctl.cli import cli
from quadctl.control import registry
from quadctl.control.interface import ControllerInterfaceError
from quadctl.experiments.loader import ScenarioError
from quadctl.sim.batch import run_batch

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "controllers" / "pd_hover.toml"
SHORT = {"sim.duration": 6.0}
NOISY = {"sensor.sigma_position": 0.05, "sensor.sigma_angle": 0.01, "sensor.rates": "filtered",
         "plant.ground_effect": True}


class PlainPythonPD:
    """The law of examples/controllers/pd_hover.py written again in plain Python and numpy
    (vectors instead of rows), to fly through ``simulate(controller=...)``."""

    name = "pd_hover, plain Python"

    def __init__(self, kp_xy=1.0, kd_xy=1.8, kp_z=4.0, kd_z=4.0, kp_att=100.0, kd_att=20.0,
                 kp_psi=25.0, kd_psi=10.0, tilt_max_deg=30.0):
        self.kp = np.array([kp_xy, kp_xy, kp_z])
        self.kd = np.array([kd_xy, kd_xy, kd_z])
        self.kp_att, self.kd_att = kp_att, kd_att
        self.kp_psi, self.kd_psi = kp_psi, kd_psi
        self.tilt = math.radians(tilt_max_deg)

    def reset(self, *, model, control_period, x0):
        self.g, self.l = model.g, model.l

    def step(self, t, y, r):
        pos, euler, vel, rates = y[0:3], y[3:6], y[6:9], y[9:12]
        a = r[6:9] - self.kd * (vel - r[3:6]) - self.kp * (pos - r[0:3])
        phi, theta, psi = euler
        u1 = max(a[2] + self.g, 0.0) / (math.cos(phi) * math.cos(theta))
        theta_c = float(np.clip((a[0] * math.cos(psi) + a[1] * math.sin(psi)) / self.g,
                                -self.tilt, self.tilt))
        phi_c = float(np.clip((a[0] * math.sin(psi) - a[1] * math.cos(psi)) / self.g,
                              -self.tilt, self.tilt))
        u2 = (self.kp_att * (phi_c - phi) - self.kd_att * rates[0]) / self.l
        u3 = (self.kp_att * (theta_c - theta) - self.kd_att * rates[1]) / self.l
        u4 = r[17] + self.kd_psi * (r[16] - rates[2]) + self.kp_psi * (r[15] - psi)
        return [u1, u2, u3, u4]


def test_example_flies_the_paper_mission_and_lands():
    r = quadctl.simulate(str(EXAMPLE))
    assert r.status == "completed"
    assert r.controller == "pd_hover"
    assert r.metrics["final_position_error_m"] < 0.01
    assert r.internal_names == ("phi_c", "theta_c")
    # The commanded tilt never exceeds the law's limit.
    assert np.abs(r.internals).max() <= math.radians(30.0) + 1e-12


def test_plain_python_twin_flies_the_same_trajectory():
    sc = quadctl.load_scenario(str(EXAMPLE), {**NOISY, "sim.duration": 8.0})
    a = quadctl.simulate(sc, seed=3)
    b = quadctl.simulate(sc, seed=3, controller=PlainPythonPD())
    assert b.status == a.status == "completed"
    assert b.controller == "pd_hover, plain Python"
    assert np.abs(a.x[:, :3] - b.x[:, :3]).max() < 1e-9
    assert np.abs(a.x[:, 3:6] - b.x[:, 3:6]).max() < 1e-9
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-6)
    # Same noise, same sensor: the measurements differ only through the trajectory.
    assert np.abs(a.measurement[:, :6] - b.measurement[:, :6]).max() < 1e-9


def test_user_controller_batch_is_bit_identical_to_simulate():
    sc = quadctl.load_scenario(str(EXAMPLE), {**NOISY, **SHORT})
    b = run_batch(sc, seeds=range(3), threads=2)
    for i in range(3):
        assert b.metrics(i) == quadctl.simulate(sc, seed=i).metrics


@pytest.mark.parametrize("kind", registry.registered_kinds())
def test_every_registered_kind_batch_of_one_equals_simulate(kind):
    sc = quadctl.load_scenario("paper-asmc-noise", {"controller": {"kind": kind}, **SHORT})
    r = quadctl.simulate(sc, seed=5)
    b = run_batch(sc, seeds=[5])
    assert b.metrics(0) == r.metrics
    assert b.status(0) == r.status


def test_user_kind_pickles_by_spec_and_dumps_its_spec():
    sc = quadctl.load_scenario(str(EXAMPLE))
    spec = f"{EXAMPLE.with_suffix('.py')}:PDHover"
    assert sc.model_dump()["controller"]["kind"] == spec
    again = pickle.loads(pickle.dumps(sc))
    assert again == sc
    assert quadctl.load_scenario(sc) == sc          # dump and validate again


def test_relative_kind_is_found_beside_the_scenario(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                     # not the folder of the scenario
    sc = quadctl.load_scenario(str(EXAMPLE))
    assert type(sc.controller).__name__ == "PDHover"


def test_rotation_matrix_and_body_rates_of_the_measurement(tmp_path):
    """A controller with uses_rotation logs y[12:24]; they equal R(phi, theta, psi) of eq. (1)
    (scipy's intrinsic Z-Y-X rotation) and the body rates of the measured Euler rates."""
    (tmp_path / "probe.py").write_text(textwrap.dedent('''
        from typing import ClassVar, Literal
        import numpy as np
        from quadctl.control import Controller, compiled

        @compiled
        def probe_step(cp, cs, t, y, r, u, internals, work):
            for i in range(12):
                internals[i] = y[12 + i]
            u[0] = 9.81
            u[1] = 0.3
            u[2] = -0.2
            u[3] = 0.1

        class Probe(Controller):
            kind: Literal["probe"] = "probe"
            step: ClassVar = probe_step
            internals: ClassVar[tuple] = tuple(f"y{i}" for i in range(12, 24))
            uses_rotation: ClassVar[bool] = True

            def init(self, model, control_period, x0):
                return np.zeros(1), np.zeros(0)
        '''))
    sc = quadctl.load_scenario("paper-fl", {"controller": {"kind": f"{tmp_path}/probe.py:Probe"},
                                            "sensor.sigma_angle": 0.01, "sensor.rates": "filtered",
                                            "sim.duration": 1.0})
    r = quadctl.simulate(sc, seed=1)
    m = r.measurement
    R = Rotation.from_euler("ZYX", np.column_stack([m[:, 5], m[:, 4], m[:, 3]])).as_matrix()
    np.testing.assert_allclose(r.internals[:, :9], R.reshape(-1, 9), atol=1e-14)
    phi, theta = m[:, 3], m[:, 4]
    dphi, dtheta, dpsi = m[:, 9], m[:, 10], m[:, 11]
    # omega = W(phi, theta) eta' for Z-Y-X angles, checked against R^T R' by finite differences.
    omega = np.column_stack([dphi - np.sin(theta) * dpsi,
                             np.cos(phi) * dtheta + np.sin(phi) * np.cos(theta) * dpsi,
                             -np.sin(phi) * dtheta + np.cos(phi) * np.cos(theta) * dpsi])
    np.testing.assert_allclose(r.internals[:, 9:], omega, atol=1e-14)
    # The third column of R is the thrust direction of (5)-(7).
    x = r.x
    R_true = Rotation.from_euler("ZYX", np.column_stack([x[:, 5], x[:, 4], x[:, 3]]))
    Rm = R_true.as_matrix()
    phi_t, th_t, ps_t = x[:, 3], x[:, 4], x[:, 5]
    np.testing.assert_allclose(Rm[:, 0, 2], np.cos(phi_t) * np.sin(th_t) * np.cos(ps_t)
                               + np.sin(phi_t) * np.sin(ps_t), atol=1e-14)
    # Body rates from the true state agree with R^T dR/dt (central differences).
    T = sc.sim.control_period
    dR = (Rm[2:] - Rm[:-2]) / (2 * T)
    Om = np.einsum("nji,njk->nik", Rm[1:-1], dR)
    w_fd = np.column_stack([Om[:, 2, 1], Om[:, 0, 2], Om[:, 1, 0]])
    ph, th = x[1:-1, 3], x[1:-1, 4]
    dph, dth, dps = x[1:-1, 9], x[1:-1, 10], x[1:-1, 11]
    w = np.column_stack([dph - np.sin(th) * dps, np.cos(ph) * dth + np.sin(ph) * np.cos(th) * dps,
                         -np.sin(ph) * dth + np.cos(ph) * np.cos(th) * dps])
    assert np.abs(w - w_fd).max() < 1e-4


def test_edited_user_file_is_compiled_afresh(tmp_path):
    """The loop is cached per controller; an edit of the user's file must not run stale."""
    src = textwrap.dedent('''
        from typing import ClassVar, Literal
        import numpy as np
        from quadctl.control import Controller, compiled

        @compiled
        def hover_step(cp, cs, t, y, r, u, internals, work):
            u[0] = THRUST
            u[1] = 0.0
            u[2] = 0.0
            u[3] = 0.0

        class Hover(Controller):
            kind: Literal["hover"] = "hover"
            step: ClassVar = hover_step

            def init(self, model, control_period, x0):
                return np.zeros(1), np.zeros(0)
        ''')
    f = tmp_path / "hover.py"
    over = {"controller": {"kind": f"{f}:Hover"}, "mission.start_attitude_deg": [0.0, 0.0, 0.0],
            "sim.duration": 1.0}
    f.write_text(src.replace("THRUST", "9.81"))
    z1 = quadctl.simulate(quadctl.load_scenario("paper-fl", over)).metrics["final_z_m"]
    f.write_text(src.replace("THRUST", "10.81"))
    z2 = quadctl.simulate(quadctl.load_scenario("paper-fl", over)).metrics["final_z_m"]
    assert z1 == pytest.approx(20.0, abs=1e-9)            # hover: z stays at the start
    # z'' = 1 m/s^2 for 1 s: 0.5 m up (the last row is at t = 1 s).
    assert z2 == pytest.approx(20.5, abs=1e-9)


def test_entry_point_controller(tmp_path, monkeypatch):
    """An installed package's entry point (a dist-info on sys.path) names the example's class;
    the class reached this way is the file's, and flies on the loop already compiled for it."""
    dist = tmp_path / "mypd-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mypd\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[quadctl.controllers]\nmy-pd = pd_hover:PDHover\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(EXAMPLE.parent))
    assert "my-pd" in registry.known_kinds()
    sc = quadctl.load_scenario("paper-fl", {"controller": {"kind": "my-pd"}, **SHORT})
    assert type(sc.controller).__name__ == "PDHover"
    by_file = quadctl.load_scenario(str(EXAMPLE), SHORT)
    assert type(sc.controller).kernel_key() == type(by_file.controller).kernel_key()
    assert quadctl.simulate(sc).metrics == quadctl.simulate(by_file).metrics


def test_module_colon_class_kind(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE.parent))
    sc = quadctl.load_scenario("paper-fl", {"controller": {"kind": "pd_hover:PDHover"}, **SHORT})
    assert sc.model_dump()["controller"]["kind"] == "pd_hover:PDHover"
    assert pickle.loads(pickle.dumps(sc)) == sc
    assert quadctl.simulate(sc).status == "completed"


BAD_MODULES = {
    "syntax": ("def broken(:\n", "does not import: SyntaxError"),
    "raises": ("raise ImportError('needs a package that is missing')\n",
               "does not import: ImportError: needs a package that is missing"),
    "not-a-controller": ("class Thing:\n    pass\n", "is not a subclass of"),
    "no-step": ("from typing import Literal\nfrom quadctl.control import Controller\n"
                "class Thing(Controller):\n    kind: Literal['t'] = 't'\n"
                "    def init(self, model, control_period, x0):\n        return [0.0], []\n",
                "needs a class attribute step"),
    "wrong-arity": ("from typing import ClassVar, Literal\nfrom quadctl.control import Controller\n"
                    "def s(cp, u):\n    pass\n"
                    "class Thing(Controller):\n    kind: Literal['t'] = 't'\n"
                    "    step: ClassVar = s\n"
                    "    def init(self, model, control_period, x0):\n        return [0.0], []\n",
                    "takes 2 arguments; expected 8"),
    "bad-output": ("from typing import ClassVar, Literal\nfrom quadctl.control import Controller\n"
                   "def s(cp, cs, t, y, r, u, internals, work):\n    pass\n"
                   "class Thing(Controller):\n    kind: Literal['t'] = 't'\n"
                   "    step: ClassVar = s\n    output: ClassVar = 'moments'\n"
                   "    def init(self, model, control_period, x0):\n        return [0.0], []\n",
                   "Thing.output = 'moments'; expected one of 'u', 'wrench', 'thrusts'"),
}


@pytest.mark.parametrize("case", sorted(BAD_MODULES))
def test_bad_user_controller_is_one_line_exit_2_nothing_written(tmp_path, case):
    text, words = BAD_MODULES[case]
    (tmp_path / "bad.py").write_text(text)
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["simulate", "paper-fl", "--set",
                                   f"controller.kind='{tmp_path}/bad.py:Thing'", "--out",
                                   str(out), "--no-figures"])
    assert res.exit_code == 2, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and words in lines[0], lines
    assert "Traceback" not in res.output
    assert not out.exists() or not any(out.iterdir())


def test_unknown_kind_lists_the_registered_ones():
    with pytest.raises(ScenarioError) as exc:
        quadctl.load_scenario("paper-fl", {"controller.kind": "pdi"})
    msg = str(exc.value)
    assert "\n" not in msg and "unknown controller kind 'pdi'" in msg
    for kind in registry.registered_kinds():
        assert kind in msg
    with pytest.raises(ScenarioError, match="file 'nowhere.py' not found"):
        quadctl.load_scenario("paper-fl", {"controller.kind": "nowhere.py:X"})
    with pytest.raises(ScenarioError, match="has no class 'Nope'"):
        quadctl.load_scenario("paper-fl", {"controller.kind": f"{EXAMPLE.with_suffix('.py')}:Nope"})


def test_unknown_key_of_a_user_controller_lists_its_keys():
    with pytest.raises(ScenarioError) as exc:
        quadctl.load_scenario(str(EXAMPLE), {"controller.kp": 1.0})
    assert "controller.kp" in str(exc.value) and "kp_xy" in str(exc.value)


class _Returns:
    name = "bad"

    def __init__(self, value):
        self.value = value

    def reset(self, **kw):
        pass

    def step(self, t, y, r):
        return self.value


def test_python_controller_errors_and_nan():
    sc = quadctl.load_scenario("paper-fl", {"sim.duration": 0.5})
    with pytest.raises(ControllerInterfaceError, match=r"returned shape \(3,\); expected \(4,\)"):
        quadctl.simulate(sc, controller=_Returns([1.0, 2.0, 3.0]))
    with pytest.raises(ControllerInterfaceError, match="needs a method reset"):
        quadctl.simulate(sc, controller=object())
    r = quadctl.simulate(sc, controller=_Returns([np.nan, 0.0, 0.0, 0.0]))
    assert r.status == "diverged" and r.reason == "non-finite control input"
    assert r.t_end == 0.0
