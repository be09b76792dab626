"""File formats of the identification workflow: plan (TOML), record (``.npz``), fit result (JSON) and the
reviewed parameter file (a complete ``robot.toml`` with identified ``[links.*]`` sections).

Nothing is ever overwritten silently: writers refuse an existing path unless ``force``.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from bruce.config import RobotConfig, parse_robot
from bruce.errors import UserError
from bruce.jsonout import to_jsonable
from bruce.sysid.excitation import FourierTrajectory
from bruce.sysid.params import BODY_NAMES, N_PARAMS, params_to_link


def _check_new(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise UserError(f"{path} exists; pass --force to replace it")


def _arr(v) -> str:
    v = np.asarray(v, float)
    if v.ndim == 1:
        return "[" + ", ".join(f"{x:.17g}" for x in v) + "]"
    return "[\n" + ",\n".join("  " + _arr(r) for r in v) + ",\n]"


def write_plan(path: str | Path, trajs: dict[str, FourierTrajectory], meta: dict[str, Any], force: bool = False) -> None:
    """Plan TOML: ``[meta]`` (scalars) and one table per trajectory (``excitation``, ``validation``)."""
    p = Path(path)
    _check_new(p, force)
    lines = ["# bruce sysid plan: finite Fourier series per joint (bruce/sysid/excitation.py)",
             "# q_j(t) = offset_j + sum_l a_jl/(l w) sin(l w t) - b_jl/(l w) cos(l w t), w = 2 pi base_frequency_hz",
             "# joints: right hip_yaw..ankle then left, DH angles [rad]; a, b [rad/s]", "", "[meta]"]
    for k, v in meta.items():
        lines.append(f"{k} = {json.dumps(v)}")
    for name, t in trajs.items():
        lines += ["", f"[{name}]", f"base_frequency_hz = {t.f0:.17g}", f"offset = {_arr(t.offset)}",
                  f"a = {_arr(t.a)}", f"b = {_arr(t.b)}"]
    p.write_text("\n".join(lines) + "\n")


def read_plan(path: str | Path) -> tuple[FourierTrajectory, FourierTrajectory | None, dict]:
    """``(excitation, validation or None, meta)`` of a plan file."""
    try:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
    except FileNotFoundError:
        raise UserError(f"plan file not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"cannot parse plan {path}: {e}") from None
    if "excitation" not in d:
        raise UserError(f"{path}: no [excitation] table")
    val = FourierTrajectory.from_dict(d["validation"]) if "validation" in d else None
    return FourierTrajectory.from_dict(d["excitation"]), val, dict(d.get("meta", {}))


def save_record(path: str | Path, rec: dict, force: bool = False) -> None:
    p = Path(path)
    _check_new(p, force)
    with open(p, "wb") as fh:  # np.savez would append ".npz" to other names
        np.savez(fh, **rec)


def load_record(path: str | Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            rec = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise UserError(f"record not found: {path}") from None
    except (ValueError, OSError) as e:
        raise UserError(f"cannot read record {path}: {e}") from None
    for k in ("q", "dq", "tau", "segment", "dt_record"):
        if k not in rec:
            raise UserError(f"{path}: not a sysid record (missing '{k}')")
    return rec


def save_fit(path: str | Path, params: np.ndarray, bodies: list[str], report: dict, force: bool = False) -> None:
    """Fit result JSON: the 110 parameters (pinocchio order), the fitted body names and the report."""
    p = Path(path)
    _check_new(p, force)
    p.write_text(json.dumps(to_jsonable({"format": "bruce-sysid-fit-1", "bodies": bodies, "params": params,
                                         "report": report}), indent=1) + "\n")


def load_fit(path: str | Path) -> tuple[np.ndarray, list[str], dict]:
    try:
        d = json.loads(Path(path).read_text())
        params = np.asarray(d["params"], float)
        bodies = [str(b) for b in d["bodies"]]
    except FileNotFoundError:
        raise UserError(f"fit file not found: {path}") from None
    except (ValueError, KeyError, TypeError) as e:
        raise UserError(f"{path}: not a sysid fit file ({e})") from None
    if params.shape != (N_PARAMS * len(BODY_NAMES),) or not all(b in BODY_NAMES for b in bodies):
        raise UserError(f"{path}: expected {N_PARAMS * len(BODY_NAMES)} parameters and known body names")
    return params, bodies, dict(d.get("report", {}))


def _link_block(name: str, params: np.ndarray) -> str:
    li = params_to_link(params)
    I = li.inertia
    com = ", ".join(f"{x:.9g}" for x in li.com)
    return (f"mass = {li.mass:.9g}\ncom = [{com}]\n"
            f"inertia = [{', '.join(f'{x:.9g}' for x in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))}]\n")


def identified_toml(robot_toml_text: str, params: np.ndarray, bodies: list[str], header: str) -> str:
    """``robot.toml`` text with the ``[links.<body>]`` sections of ``bodies`` replaced by ``params`` (others and all
    comments unchanged) and ``header`` (comment lines) prepended."""
    text = robot_toml_text
    for b in bodies:
        i = BODY_NAMES.index(b) * N_PARAMS
        pat = re.compile(rf"(^\[links\.{re.escape(b)}\]\s*\n)(.*?)(?=^\[|^#|\Z)", re.S | re.M)
        if not pat.search(text):
            raise UserError(f"robot.toml has no [links.{b}] section")
        text = pat.sub(lambda m: m.group(1) + "# identified (bruce sysid apply)\n" +
                       _link_block(b, params[i:i + N_PARAMS]) + "\n", text, count=1)
    return "".join(f"# {h}\n" for h in header.splitlines()) + text


def write_identified(out: str | Path, robot: RobotConfig, robot_toml: str | Path, params: np.ndarray,
                     bodies: list[str], header: str, force: bool = False) -> RobotConfig:
    """Write the reviewed parameter file and return it parsed (it must load as a valid robot config)."""
    p = Path(out)
    _check_new(p, force)
    if p.resolve() == Path(robot_toml).resolve():
        raise UserError("refusing to overwrite the nominal robot.toml; write the identified file next to it")
    text = identified_toml(Path(robot_toml).read_text(), params, bodies, header)
    parsed = parse_robot(tomllib.loads(text), source=str(p))
    p.write_text(text)
    return parsed
