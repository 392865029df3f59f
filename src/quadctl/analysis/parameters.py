"""Every parameter of a scenario with its unit and source, for the report's parameters table."""

from __future__ import annotations

# dotted key -> (unit, source). Sources: the paper's equations, or the SPEC default and why.
PARAMETER_SOURCES = {
    "plant.mass": ("kg", "paper, eq. (45) block"),
    "plant.J1": ("N s^2/rad", "paper, eq. (45) block"),
    "plant.J2": ("N s^2/rad", "paper, eq. (45) block"),
    "plant.J3": ("N s^2/rad", "paper, eq. (45) block"),
    "plant.l": ("m", "paper, eq. (45) block"),
    "plant.g": ("m/s^2", "paper, eq. (45) block"),
    "plant.A": ("m^3/s^2", "paper, eq. (45) block (ground effect (3))"),
    "plant.z0": ("m", "paper, eq. (45) block (ground effect (3))"),
    "plant.z_cg": ("m", "SPEC default: not in the paper; gives g_r(0+) = 1.79 m/s^2 (~0.18 g)"),
    "plant.rho": ("m", "SPEC default: not in the paper; only maps u to rotor forces (4)"),
    "plant.ground_effect": ("-", "scenario: eq. (3) on or off"),
    "plant.disturbance": ("m/s^2", "not in the paper: constant disturbance, zero by default"),
    "plant.rotor_force_limits": ("N", "SPEC 1: per-rotor thrust limited through the mixer; "
                                      "unlimited by default"),
    "model.mass": ("kg", "controller's nominal model; = plant by default"),
    "model.J1": ("N s^2/rad", "controller's nominal model; = plant by default"),
    "model.J2": ("N s^2/rad", "controller's nominal model; = plant by default"),
    "model.J3": ("N s^2/rad", "controller's nominal model; = plant by default"),
    "model.l": ("m", "controller's nominal model; = plant by default"),
    "model.g": ("m/s^2", "controller's nominal model; = plant by default"),
    "mission.start": ("m", "paper, section 5 and eq. (45) block"),
    "mission.waypoints": ("m", "paper, section 5: via (20, -10, 10), land at (0, 0, 0)"),
    "mission.leg_durations": ("s", "SPEC default: 15 s per leg (peak speed ~4 m/s)"),
    "mission.hold": ("s", "SPEC default: hold the landing point to 45 s"),
    "mission.start_attitude_deg": ("deg", "paper, eq. (45) block (erratum: 2nd phi(0) is "
                                          "theta(0))"),
    "mission.psi_d": ("rad", "SPEC default"),
    "sensor.sigma_position": ("m", "paper, section 5: 0.05 m (noise scenarios)"),
    "sensor.sigma_angle": ("rad", "paper, section 5: 0.01 rad (noise scenarios)"),
    "sensor.rates": ("-", "SPEC 5: true states (noise-free), dirty derivative, or raw difference"),
    "sensor.tau_v": ("s", "SPEC default: the paper's unnamed 'first order filter'"),
    "sensor.velocity_limit": ("m/s", "SPEC default: the paper's unnamed 'saturation'"),
    "sensor.rate_limit": ("rad/s", "SPEC default: the paper's unnamed 'saturation'"),
    "sim.dt": ("s", "SPEC 7: RK4 step"),
    "sim.control_rate_hz": ("Hz", "SPEC 5: controller and sampling rate"),
    "sim.duration": ("s", "mission length unless set"),
    "sim.seed": ("-", "the one seed of the run"),
    "sim.position_error_limit": ("m", "SPEC 7: divergence rule"),
    "sim.tilt_metric_from": ("s", "SPEC 8: tilt criterion applies after 5 s"),
    "sim.estimate_window": ("s", "window of the ground-effect estimate metrics"),
    "controller.Q": ("-", "paper, eq. (46): Q = diag(1, 10, 5, 1) on (e, e', e'', e''')"),
    "controller.R": ("-", "paper, eq. (46): R = 0.01"),
    "controller.gains": ("-", "computed by LQR at run time unless given"),
    "controller.k_psi1": ("1/s", "SPEC default: yaw PD (25), derivative gain"),
    "controller.k_psi2": ("1/s^2", "SPEC default: yaw PD (25), proportional gain"),
    "controller.u1_min": ("m/s^2", "SPEC default: singularity guard of D"),
    "controller.literal": ("-", "erratum demonstration: the law as printed in (22)-(24)"),
    "controller.K": ("1/s", "paper, eq. (45) block: K = diag(1, 1, 0.7, 5, 5, 10)"),
    "controller.C": ("-", "paper, eq. (45) block: C = (5, 5, 5, 1, 1, 1)"),
    "controller.k_phi": ("1/s", "paper, eq. (45) block: k_phi = 5"),
    "controller.k_theta": ("1/s", "paper, eq. (45) block: k_theta = 5"),
    "controller.sigma": ("-", "paper, section 5: S used instead of sign(S)"),
    "controller.boundary_layer": ("-", "width Phi of sat(S/Phi), when selected"),
    "controller.inverse": ("-", "SPEC 4: exact G^-1 by default; the paper's small-angle G^-1 "
                                "optional"),
    "controller.gamma": ("-", "paper, eq. (45) block: Gamma = diag(1, 1, 0, 0, 0, 0)"),
    "controller.omega": ("-", "SPEC default: Omega = 1 on z"),
    "controller.angle_limit_deg": ("deg", "SPEC default: saturation of phi_c, theta_c"),
    "controller.u1_min_g": ("g", "physical thrust range: u1 >= 0 (ideal thrust: -inf)"),
    "controller.u1_max_g": ("g", "SPEC default: u1 <= 2.5 g"),
    "controller.filter_omega": ("rad/s", "SPEC default: command filter (SPEC: unstable below "
                                         "~25 rad/s; measured here: below ~15)"),
    "controller.literal37": ("-", "erratum demonstration: the printed sign of (37)"),
}


def flatten(data: dict, prefix: str = "") -> dict:
    """Nested scenario data -> {dotted key: value} (lists kept whole)."""
    out = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def parameter_rows(scenario) -> list[dict]:
    """Rows (key, value, unit, source) of every parameter of `scenario`."""
    rows = []
    data = scenario.model_dump(exclude={"name", "description", "figures"})
    for key, value in flatten(data).items():
        if key == "controller.kind":
            continue
        unit, source = PARAMETER_SOURCES.get(key, ("", ""))
        rows.append({"key": key, "value": value, "unit": unit, "source": source})
    return rows
