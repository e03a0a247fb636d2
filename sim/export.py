"""Exports of a preset: re-importable JSON, a ROS 2 parameter file, a C header.

The ROS 2 file is ``<node>: ros__parameters: ...`` with flat arrays (ROS parameters
hold no nested lists); the C header holds the gains, limits, control period, wheel
angles and the decoupling matrix B⁺ as ``static const float`` with a comment giving
each one's meaning and unit, and compiles as C99 with ``-Wall -Werror``.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np

from .config import Config
from .errors import ExportError
from .kinematics import b_pinv, damping_compensation, mapping_matrix
from .presets import preset_document

FORMATS = ("json", "yaml", "c")
DEFAULT_NODE = "omnituner_controller"
_ROS_NODE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _f(v: float) -> str:
    """A float YAML 1.1 reads as a float (9 significant digits; '1.0e-05', not '1e-05')."""
    text = f"{float(v):.9g}"
    mantissa, e, exp = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + (e + exp if e else "")


def export_json(config: Config, name: str, note: str = "",
                metrics: dict[str, Any] | None = None, saved_at: str = "") -> str:
    return json.dumps(preset_document(config, name, note, saved_at, metrics), indent=2,
                      allow_nan=False) + "\n"


def _matrices(config: Config) -> dict[str, np.ndarray]:
    r, c, m = config.robot, config.controller, config.motor
    out = {"b_pinv": b_pinv(r.wheel_angles_deg, r.L),
           "mapping": mapping_matrix(r.wheel_angles_deg, r.L, c.mapping)}
    comp = np.zeros((r.n_wheels, 3))
    if c.mapping == "compensated":
        comp = damping_compensation(r.wheel_angles_deg, r.L, m.beta / m.alpha)
    out["compensation"] = comp
    for a in out.values():  # round-off below 1e-12 is zero, not -1.3e-14
        a[np.abs(a) < 1e-12] = 0.0
    return out


def export_ros_yaml(config: Config, name: str, node: str = DEFAULT_NODE) -> str:
    """A ROS 2 parameter file for ``node``."""
    if not _ROS_NODE.match(node):
        raise ExportError(f"ROS node name {node!r} must be letters, digits and '_'")
    c, r, m = config.controller, config.robot, config.motor
    mats = _matrices(config)

    def arr(a) -> str:
        return "[" + ", ".join(_f(v) for v in np.ravel(a)) + "]"

    safe = name.replace("\n", " ")
    lines = [
        f"# omnituner preset {safe!r}: gains for the PD loops of Safavi et al. (2005).",
        "# Matrices are row-major, N_wheels x 3: U = mapping_matrix [F_body_x, F_body_y,",
        "# W_theta] + compensation_matrix [v_body_x, v_body_y, omega] (zero unless mapping",
        "# is compensated).",
        f"{node}:",
        "  ros__parameters:",
        f"    preset_name: {json.dumps(safe)}",
        f"    control_rate_hz: {_f(c.rate_hz)}",
        f"    control_period_s: {_f(c.period)}",
        f"    mapping: {c.mapping}",
        f"    derivative_on: {c.derivative}",
        "    position:",
        f"      kp: {_f(c.position.kp)}  # [V/m]",
        f"      kd: {_f(c.position.kd)}  # [V s/m]",
        f"      limit: {_f(c.position.limit)}  # [V] on |F|",
        "    heading:",
        f"      kp: {_f(c.heading.kp)}  # [V/rad]",
        f"      kd: {_f(c.heading.kd)}  # [V s/rad]",
        f"      limit: {_f(c.heading.limit)}  # [V] on |W_theta|",
        f"    supply_voltage: {_f(m.u_max)}  # [V]",
        f"    n_wheels: {r.n_wheels}",
        f"    wheel_angles_deg: {arr(r.wheel_angles_deg)}",
        f"    wheel_distance: {_f(r.L)}  # [m]",
        f"    b_pinv: {arr(mats['b_pinv'])}  # decoupling matrix B+ [-, -, 1/m]",
        f"    mapping_matrix: {arr(mats['mapping'])}",
        f"    compensation_matrix: {arr(mats['compensation'])}  # [V s/m, V s/m, V s/rad]",
        "",
    ]
    return "\n".join(lines)


def _c_ident(name: str) -> str:
    ident = re.sub(r"[^A-Za-z0-9]", "_", name).upper()
    return ident if ident and not ident[0].isdigit() else f"P_{ident}"


def export_c_header(config: Config, name: str, prefix: str = "OT") -> str:
    """A C99 header with the preset as ``static const float`` constants."""
    c, r, m = config.controller, config.robot, config.motor
    mats = _matrices(config)
    n = r.n_wheels
    safe = re.sub(r"[^A-Za-z0-9 _.\-]", "_", name)
    guard = f"{prefix}_PRESET_{_c_ident(name)}_H"

    def scalar(cname: str, v: float, what: str) -> str:
        return f"static const float {prefix}_{cname} = {_cf(v)}; /* {what} */"

    def matrix(cname: str, a: np.ndarray, what: str) -> list[str]:
        rows = ",\n".join("    {" + ", ".join(_cf(v) for v in row) + "}" for row in a)
        return [f"/* {what} */",
                f"static const float {prefix}_{cname}[{prefix}_N_WHEELS][3] = {{\n{rows}\n}};"]

    mapping_id = {"projection": 0, "decoupled": 1, "compensated": 2}[c.mapping]
    lines = [
        f"/* omnituner preset \"{safe}\": PD gains for the robot of Safavi et al. (2005).",
        " * Generated by omnituner; C99. Position PD on the world-frame error e [m]:",
        " *   F = Kp e + Kd d, |F| clamped to POSITION_LIMIT, d the backward difference.",
        " * Heading PD on the wrapped error [rad]: W_theta = Kp e + Kd d,",
        " *   |W_theta| <= HEADING_LIMIT.",
        " * Wheel voltages: U = MAPPING_MATRIX [F_body_x, F_body_y, W_theta]"
        " + COMPENSATION_MATRIX [v_body_x, v_body_y, omega],",
        " * each clipped to +-SUPPLY_VOLTAGE. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f"#define {prefix}_N_WHEELS {n}",
        f"#define {prefix}_MAPPING_PROJECTION 0",
        f"#define {prefix}_MAPPING_DECOUPLED 1",
        f"#define {prefix}_MAPPING_COMPENSATED 2",
        f"#define {prefix}_MAPPING {mapping_id} /* {c.mapping} */",
        f"#define {prefix}_DERIVATIVE_ON_MEASUREMENT {1 if c.derivative == 'measurement' else 0}",
        "",
        scalar("POSITION_KP", c.position.kp, "position proportional gain [V/m]"),
        scalar("POSITION_KD", c.position.kd, "position derivative gain [V s/m]"),
        scalar("POSITION_LIMIT", c.position.limit, "limit on |F| [V]"),
        scalar("HEADING_KP", c.heading.kp, "heading proportional gain [V/rad]"),
        scalar("HEADING_KD", c.heading.kd, "heading derivative gain [V s/rad]"),
        scalar("HEADING_LIMIT", c.heading.limit, "limit on |W_theta| [V]"),
        scalar("CONTROL_PERIOD", c.period, "control period T [s]"),
        scalar("CONTROL_RATE", c.rate_hz, "control rate [Hz]"),
        scalar("SUPPLY_VOLTAGE", m.u_max, "wheel voltage limit [V]"),
        scalar("WHEEL_DISTANCE", r.L, "distance of each wheel from the centre L [m]"),
        "",
        "/* wheel angle a_i in the body frame [deg] */",
        f"static const float {prefix}_WHEEL_ANGLES_DEG[{prefix}_N_WHEELS] = {{"
        + ", ".join(_cf(a) for a in r.wheel_angles_deg) + "};",
        "",
        *matrix("B_PINV", mats["b_pinv"], "decoupling matrix B+ = pinv(P(0)^T): wheel forces "
                "[N] from (F_x [N], F_y [N], tau [N m]); columns [-, -, 1/m]"),
        "",
        *matrix("MAPPING_MATRIX", mats["mapping"], "the mapping in use: U [V] from "
                "(F_body_x [V], F_body_y [V], W_theta [V])"),
        "",
        *matrix("COMPENSATION_MATRIX", mats["compensation"], "back-EMF compensation: U [V] "
                "from (v_body_x [m/s], v_body_y [m/s], omega [rad/s]); zero unless compensated"),
        "",
        f"#endif /* {guard} */",
        "",
    ]
    return "\n".join(lines)


def _cf(v: float) -> str:
    v = float(v)
    if not math.isfinite(v):
        raise ExportError("cannot export a non-finite number")
    text = f"{v:.9g}"
    if "e" not in text and "." not in text:
        text += ".0"
    return text + "f"


def export(config: Config, name: str, fmt: str, note: str = "",
           metrics: dict[str, Any] | None = None, node: str = DEFAULT_NODE) -> str:
    if fmt == "json":
        return export_json(config, name, note, metrics)
    if fmt == "yaml":
        return export_ros_yaml(config, name, node)
    if fmt == "c":
        return export_c_header(config, name)
    raise ExportError(f"format must be one of {', '.join(FORMATS)} (got {fmt!r})")


def filename(name: str, fmt: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9_.\-]", "_", name) or "preset"
    return {"json": f"{stem}.json", "yaml": f"{stem}.yaml", "c": f"{stem}.h"}[fmt]
