"""Campaign files: parsing, validation and the per-run inputs.

A campaign file is TOML::

    [campaign]
    name = "push15"
    seed = 7                  # the whole campaign is a pure function of this file
    runs = 200
    scenario = "walk"         # any bruce sim scenario; bruce sim options may be fixed here
    duration = 6.0
    gait = "walk"
    model = "full"            # or "rom": the reduced-order walker on the same samples (bruce.campaign.rom_run)
    preview = 3               # optional: the planner's preview steps N (bruce sim --preview; default the gait set's)
    [sample]                  # uniform ranges [lo, hi]; a fixed value is a one-element list
    push_force = [15.0, 15.0]     # N
    push_angle = [0.0, 360.0]     # deg, heading frame (0 forward, 90 left)
    push_time = [2.0, 4.0]        # s
    push_duration = [0.1, 0.1]    # s
    vx = [0.3]                    # m/s
    [grid]                    # optional: every combination of these lists (cycled over the run index)
    yaw_rate = [0.0, 0.2]
    push_body = ["torso", "thigh_r"]   # the link the sampled push hits (bruce sim --push T:F:ANGLE:DUR:BODY)

Run ``i`` draws its uniform samples from a generator seeded by ``SeedSequence([seed, i])`` (the run's own seed, kept
in its row), so a run's inputs depend on the file and its index only: not on the worker, the order of completion or
how many runs came before. With a ``[grid]``, run ``i`` takes grid point ``i mod G`` (``runs`` defaults to ``G``).

Every error is a :class:`bruce.errors.UserError` naming the file and the key (one line, exit 2 in the CLI).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bruce.campaign.rom_run import MODELS, rom_setup
from bruce.campaign.run import build_run_scenario, sim_args
from bruce.errors import UserError

FIXED_KEYS = ("scenario", "duration", "gait", "vx", "vy", "yaw_rate", "terrain", "push", "sensor_fault", "preview",
              "random_pushes")
"""``bruce sim`` options a campaign may fix in ``[campaign]`` (``push``/``sensor_fault``: lists of the CLI specs)."""

FLOAT_SAMPLED = ("push_force", "push_angle", "push_time", "push_duration", "vx", "vy", "yaw_rate", "duration")
"""Keys sampled uniformly in ``[sample]`` (or listed in ``[grid]``); units N, deg, s, s, m/s, m/s, rad/s, s."""

INT_SAMPLED = ("terrain_seed", "push_seed")
"""Integer keys (uniform integers ``lo..hi`` inclusive in ``[sample]``): the random terrain's seed, the seed of
``random_pushes`` (``bruce sim --random-pushes SPEC --seed S``)."""

GRID_ONLY = ("gait", "terrain", "scenario", "push_body")
"""String keys that may be listed in ``[grid]``."""

PUSH_KEYS = ("push_force", "push_angle", "push_time", "push_duration")
PUSH_DURATION_DEFAULT = 0.1   # s, as bruce sim --push T:F:ANGLE without DUR


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign file. ``fixed``: bruce sim options; ``sample``: key -> (lo, hi) (lo == hi: fixed);
    ``grid``: key -> values; ``digest``: hash of everything that determines the runs' inputs except ``runs`` (and
    the ``model``, ``"full"`` or ``"rom"``: a rom campaign's digest differs from the full one's, its samples not)."""

    name: str
    seed: int
    runs: int
    fixed: dict[str, Any]
    sample: dict[str, tuple[float, float]]
    grid: dict[str, list[Any]]
    path: str = ""
    digest: str = ""
    text: str = field(default="", repr=False)
    model: str = "full"

    def grid_points(self) -> list[dict[str, Any]]:
        """Every combination of the ``[grid]`` lists, in file order (one empty point without a grid)."""
        keys = list(self.grid)
        return [dict(zip(keys, vals)) for vals in itertools.product(*(self.grid[k] for k in keys))]

    def run_seed(self, index: int) -> int:
        """Seed of run ``index`` (uint32): ``SeedSequence([campaign seed, index])``."""
        return int(np.random.SeedSequence([self.seed, index]).generate_state(1)[0])

    def run_inputs(self, index: int) -> dict[str, Any]:
        """The sampled and grid inputs of run ``index`` (the ``in.*`` columns of its row)."""
        rng = np.random.default_rng(self.run_seed(index))
        out: dict[str, Any] = {}
        for k in sorted(self.sample):          # a fixed order of draws: the inputs depend on the file only
            lo, hi = self.sample[k]
            if k in INT_SAMPLED:
                out[k] = int(rng.integers(int(lo), int(hi) + 1))
            else:
                out[k] = float(lo) if lo == hi else float(rng.uniform(lo, hi))
        points = self.grid_points()
        out.update(points[index % len(points)])
        return out


def _err(path: str, where: str, msg: str) -> UserError:
    return UserError(f"{path}: {where}: {msg}")


def _number(path: str, where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _err(path, where, f"expected a finite number, got {v!r}")
    return float(v)


def _check_fixed(path: str, key: str, v: Any) -> Any:
    if key in ("scenario", "gait", "terrain", "random_pushes"):
        if not isinstance(v, str):
            raise _err(path, f"[campaign] {key}", f"expected a string, got {v!r}")
        return v
    if key in ("push", "sensor_fault"):
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise _err(path, f"[campaign] {key}", f"expected a list of strings like bruce sim --{key.replace('_', '-')}, "
                       f"got {v!r}")
        return list(v)
    if key == "preview":
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise _err(path, "[campaign] preview", f"expected an integer >= 1 (preview steps), got {v!r}")
        return v
    return _number(path, f"[campaign] {key}", v)


def parse_campaign(text: str, path: str = "<campaign>") -> Campaign:
    """Parse and validate a campaign file's text (see the module docstring)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"{path}: not valid TOML: {e}") from None
    unknown = sorted(set(doc) - {"campaign", "sample", "grid"})
    if unknown:
        raise UserError(f"{path}: unknown table(s) {', '.join(unknown)} (expected [campaign], [sample], [grid])")
    c = doc.get("campaign")
    if not isinstance(c, dict):
        raise UserError(f"{path}: missing [campaign] table")
    sample_t, grid_t = doc.get("sample", {}), doc.get("grid", {})
    for name, t in (("sample", sample_t), ("grid", grid_t)):
        if not isinstance(t, dict):
            raise UserError(f"{path}: [{name}] must be a table")
    bad = sorted(set(c) - {"name", "seed", "runs", "model", *FIXED_KEYS})
    if bad:
        raise _err(path, "[campaign]", f"unknown key {bad[0]!r} (known: name, seed, runs, model, "
                   f"{', '.join(FIXED_KEYS)})")
    model = c.get("model", "full")
    if model not in MODELS:
        raise _err(path, "[campaign] model", f"expected one of {', '.join(MODELS)}, got {model!r}")
    name = c.get("name")
    if not isinstance(name, str) or not name or not all(ch.isalnum() or ch in "-_." for ch in name):
        raise _err(path, "[campaign] name", f"expected a non-empty name of letters, digits, - _ . ; got {name!r}")
    seed = c.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(path, "[campaign] seed", f"expected an integer >= 0, got {seed!r}")
    fixed = {k: _check_fixed(path, k, c[k]) for k in FIXED_KEYS if k in c}

    sample: dict[str, tuple[float, float]] = {}
    for k, v in sample_t.items():
        where = f"[sample] {k}"
        if k not in FLOAT_SAMPLED + INT_SAMPLED:
            raise _err(path, where, f"unknown key (sampled keys: {', '.join(FLOAT_SAMPLED + INT_SAMPLED)})")
        if not isinstance(v, list) or len(v) not in (1, 2):
            raise _err(path, where, f"expected [lo, hi] or [value], got {v!r}")
        vals = [_number(path, where, x) for x in v]
        lo, hi = vals[0], vals[-1]
        if lo > hi:
            raise _err(path, where, f"lo > hi in {v!r}")
        if k in INT_SAMPLED and not all(float(x).is_integer() for x in vals):
            raise _err(path, where, f"expected integers, got {v!r}")
        sample[k] = (lo, hi)

    grid: dict[str, list[Any]] = {}
    for k, v in grid_t.items():
        where = f"[grid] {k}"
        if k not in FLOAT_SAMPLED + INT_SAMPLED + GRID_ONLY:
            raise _err(path, where, f"unknown key (grid keys: {', '.join(FLOAT_SAMPLED + INT_SAMPLED + GRID_ONLY)})")
        if not isinstance(v, list) or not v:
            raise _err(path, where, f"expected a non-empty list, got {v!r}")
        if k in GRID_ONLY:
            if not all(isinstance(x, str) for x in v):
                raise _err(path, where, f"expected strings, got {v!r}")
            grid[k] = list(v)
        elif k in INT_SAMPLED:
            if not all(isinstance(x, int) and not isinstance(x, bool) for x in v):
                raise _err(path, where, f"expected integers, got {v!r}")
            grid[k] = list(v)
        else:
            grid[k] = [_number(path, where, x) for x in v]

    for k in sorted(set(sample) & set(grid)):
        raise _err(path, k, "both in [sample] and [grid]")
    for k in sorted((set(sample) | set(grid)) & set(fixed)):
        raise _err(path, k, "fixed in [campaign] and also sampled: give it in one place")
    varied = set(sample) | set(grid)
    if varied & {*PUSH_KEYS, "push_body"}:
        missing = [k for k in ("push_force", "push_angle", "push_time") if k not in varied]
        if missing:
            raise _err(path, "[sample]", f"a sampled push needs {', '.join(missing)} too")
    if "push_seed" in varied and "random_pushes" not in fixed:
        raise _err(path, "push_seed", "seeds random_pushes: set [campaign] random_pushes = "
                   "\"N:FMIN-FMAX:DURMIN-DURMAX\"")
    if "terrain_seed" in varied and "slats" not in ([fixed.get("terrain")] + grid.get("terrain", [])):
        raise _err(path, "terrain_seed", "only the random terrain has a seed: set terrain = \"slats\"")

    n_grid = math.prod(len(v) for v in grid.values()) if grid else 1
    runs = c.get("runs", n_grid if grid else None)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise _err(path, "[campaign] runs", f"expected an integer >= 1, got {runs!r}")
    # the model joins the hash only when it is not the full robot: the digests of the files written before it existed
    # (and of their results folders) stay the same
    canon = json.dumps({"name": name, "seed": seed, "fixed": fixed, "sample": {k: list(v) for k, v in sample.items()},
                        "grid": grid, **({"model": model} if model != "full" else {})}, sort_keys=True)
    camp = Campaign(name, seed, runs, fixed, sample, grid, path, hashlib.sha256(canon.encode()).hexdigest(), text,
                    model)
    # every grid point must make a valid scenario (unknown scenario/gait/terrain, velocity on a standing scenario):
    # checked here so that a bad file is one line before any worker starts
    for i in range(min(n_grid, runs)):
        try:
            scen = build_run_scenario(camp.fixed, camp.run_inputs(i))
            if model == "rom":
                rom_setup(scen, sim_args(camp.fixed, camp.run_inputs(i)).gait or "walk", fixed.get("preview"))
        except UserError as e:
            raise UserError(f"{path}: run {i}: {e}") from None
    return camp


def load_campaign(path: str | Path) -> Campaign:
    """Read and parse a campaign file (:class:`UserError` if missing or invalid)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise UserError(f"{path}: cannot read campaign file: {e.strerror}") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file") from None
    return parse_campaign(text, str(path))
