"""Design studies defined in TOML study files: sweeps, sensitivities, optimization,
least closing energy, Monte Carlo reliability and reliability-based design (the least
design value for a target probability of failure,
:mod:`toggledyn.design.reliability_study`).

A study file names a model (a path relative to the study file, or a bundled
example), the responses to compute (:data:`toggledyn.design.responses.RESPONSES`), the
design variables (model paths, :mod:`toggledyn.design.variables`, or the
pseudo-variables of :data:`toggledyn.design.execute.PSEUDO_VARIABLES`) and one study
``kind``.  :func:`load_study` reads and checks it (unknown keys, responses, paths,
units and bounds are errors naming the key); :func:`run_study` runs it and returns a
:class:`StudyResult`.  ``docs/studies.md`` documents the format.

Every design goes through one *evaluator* (design → responses).  The default
simulates the model variant (:class:`~toggledyn.design.execute.ModelEvaluator`); any
callable may be injected (``run_study(study, evaluator=f)``), e.g. an analytic
function with a known optimum.  Designs are evaluated in batches on all local cores,
or on a Dask cluster, and stream into an SQLite study file
(:class:`~toggledyn.design.store.StudyStore`) from which a rerun resumes.

Units: every number inside is SI (m, kg, s, N, rad, J); variables are *shown* in the
``unit`` each declares.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toggledyn.design.execute import PSEUDO_VARIABLES, Evaluator, ModelEvaluator, Runner
from toggledyn.design.store import Row, StudyStore
from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism, Prismatic, Revolute
from toggledyn.model.units import (
    DIMENSIONS,
    PLAUSIBLE_MIN,
    SI_UNITS,
    plain_number,
    shown,
    to_si,
)

SCHEMA_VERSION = 1
KINDS = ("sweep", "sensitivity", "optimize", "minimum-energy", "montecarlo", "fit",
         "reliability-design")

#: the table of settings each kind reads (at most one per study)
_KIND_TABLE = {"sweep": "sampling", "sensitivity": "sensitivity", "optimize": "optimize",
               "minimum-energy": "minimum_energy", "montecarlo": "montecarlo", "fit": "fit",
               "reliability-design": "reliability_design"}
_TOP_KEYS = {"schema_version", "kind", "name", "description", "model", "operation",
             "responses", "variables", "set", "simulation", "closing", "measured",
             "parameters", *_KIND_TABLE.values()}
_VAR_KEYS = {
    "sweep": {"path", "lower", "upper", "n", "values", "unit"},
    "sensitivity": {"path", "value", "step", "unit"},
    "optimize": {"path", "lower", "upper", "start", "unit"},
    "fit": {"path", "lower", "upper", "start", "unit"},
    "montecarlo": {"path", "distribution", "mean", "sd", "lower", "upper", "nominal",
                   "tolerance", "shape", "sigmas", "unit"},
    "reliability-design": {"path", "lower", "upper", "unit"},
}
_DIST_KEYS = _VAR_KEYS["montecarlo"] - {"path"}
#: plausible [simulation] settings: (lowest, highest, unit); beyond them a study would
#: run for hours (a tiny step, a loose tolerance that loses events) or read nonsense
_SIMULATION_RANGES = {"dt": (1e-6, 1e-2, " s"), "rtol": (1e-13, 1e-3, ""),
                      "t_end": (1e-6, 100.0, " s")}
_OPT_METHODS = ("SLSQP", "COBYLA", "COBYQA", "differential_evolution")
_CLOSING_MODES = ("preload", "stiffness", "force")

#: response unit (as in RESPONSES) → dimension for bounds given with units
_UNIT_DIMENSION = {"s": "time", "m": "length", "rad": "angle", "N": "force", "J": "energy",
                   "m/s": "velocity", "rad/s": "angular_velocity", "N*m": "torque",
                   "": "dimensionless", "%": "dimensionless"}


class StudyError(ModelError):
    """A study file is invalid, or a study cannot run as defined."""


class _LimitReachedError(Exception):
    """The evaluation limit of this run was reached (the study resumes on rerun)."""


# =============================================================================== definitions
@dataclass(frozen=True)
class Distribution:
    """A Monte Carlo distribution of one variable (SI).

    ``kind``: ``"normal"`` (``a`` = mean, ``b`` = standard deviation), ``"uniform"``
    (``a`` = lower, ``b`` = upper), ``"tolerance"`` (``a`` = nominal, ``b`` = ± tolerance;
    ``shape`` ``"uniform"`` over the band or ``"normal"`` with σ = tolerance / ``sigmas``).
    """

    kind: str
    a: float
    b: float
    shape: str = "uniform"
    sigmas: float = 3.0

    def draw(self, rng: np.random.Generator) -> float:
        """One value; a zero spread gives the centre value exactly."""
        if self.kind == "normal" or (self.kind == "tolerance" and self.shape == "normal"):
            sd = self.b if self.kind == "normal" else self.b / self.sigmas
            z = float(rng.standard_normal())
            return self.a + sd * z if sd != 0 else self.a
        u = float(rng.random())
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u if self.b != self.a else self.a
        return self.a + self.b * (2.0 * u - 1.0) if self.b != 0 else self.a

    def as_dict(self) -> dict[str, Any]:
        names = {"normal": ("mean", "sd"), "uniform": ("lower", "upper"),
                 "tolerance": ("nominal", "tolerance")}[self.kind]
        out: dict[str, Any] = {"distribution": self.kind, names[0]: self.a, names[1]: self.b}
        if self.kind == "tolerance":
            out.update(shape=self.shape, sigmas=self.sigmas)
        return out


@dataclass(frozen=True)
class Variable:
    """A design variable of a study.

    ``path``: model path or pseudo-variable; ``dimension``: its
    :data:`~toggledyn.model.units.DIMENSIONS` name; ``nominal``: the model's value (SI;
    1 for a pseudo-variable); ``lower``/``upper``: bounds (SI) where the kind uses them;
    ``values``: explicit sweep values; ``n``: sweep points; ``start``: optimizer start;
    ``value``/``step``: sensitivity base value and absolute step; ``distribution``:
    Monte Carlo distribution; ``unit``: display unit, ``scale``: SI value of one display
    unit.
    """

    path: str
    dimension: str
    nominal: float
    lower: float | None = None
    upper: float | None = None
    values: tuple[float, ...] | None = None
    n: int | None = None
    start: float | None = None
    value: float | None = None
    step: float | None = None
    distribution: Distribution | None = None
    unit: str = ""
    scale: float = 1.0

    def display(self, si: float) -> float:
        """``si`` in the variable's display unit."""
        return si / self.scale

    @property
    def label(self) -> str:
        return f"{self.path} [{self.unit}]" if self.unit else self.path

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"path": self.path, "dimension": self.dimension,
                               "nominal": self.nominal, "unit": self.unit}
        for k in ("lower", "upper", "n", "start", "value", "step"):
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        if self.values is not None:
            out["values"] = list(self.values)
        if self.distribution is not None:
            out.update(self.distribution.as_dict())
        return out


@dataclass(frozen=True)
class Criterion:
    """A condition on one response: ``min ≤ value ≤ max`` (SI; either may be None).

    ``scale`` normalizes the margin used by the optimizer (default |bound|, or 1 for a
    bound of 0).  NaN (undefined) never satisfies a criterion.
    """

    response: str
    min: float | None = None
    max: float | None = None
    scale: float | None = None

    def margins(self, value: float) -> list[float]:
        """Normalized margins (≥ 0 satisfied), one per bound; −1 for NaN."""
        out = []
        for bound, sign in ((self.min, 1.0), (self.max, -1.0)):
            if bound is None:
                continue
            sc = self.scale or (abs(bound) if bound != 0 else 1.0)
            out.append(sign * (value - bound) / sc if math.isfinite(value) else -1.0)
        return out

    def satisfied(self, value: float) -> bool:
        return all(m >= 0 for m in self.margins(value))

    def describe(self) -> str:
        parts = []
        if self.min is not None:
            parts.append(f"{self.response} >= {self.min:g}")
        if self.max is not None:
            parts.append(f"{self.response} <= {self.max:g}")
        return " and ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        return {"response": self.response, "min": self.min, "max": self.max,
                "scale": self.scale}


@dataclass(frozen=True)
class Study:
    """A checked study definition (everything SI).

    ``config``: the kind's settings (see ``docs/studies.md``); ``definition``: the
    normalized definition whose SHA-256 is ``definition_hash`` (it includes the model
    file's text, so editing the model invalidates a study file).
    """

    kind: str
    name: str
    source: Path | None
    model: str
    model_path: Path
    model_text: str
    operation: str | None
    responses: tuple[str, ...]
    variables: tuple[Variable, ...]
    fixed: dict[str, float]
    simulation: dict[str, Any]
    closing_mode: str
    relaxation_mode: str
    closing_springs: tuple[str, ...] | None
    config: dict[str, Any]
    registry: Mapping[str, tuple[str, str]]
    definition: dict[str, Any]
    definition_hash: str
    description: str = ""

    @property
    def evaluated_responses(self) -> tuple[str, ...]:
        """Every response the designs compute: the listed ones and those the kind needs."""
        names = list(self.responses)
        extra: list[str] = []
        cfg = self.config
        if self.kind == "optimize":
            extra = [cfg["objective"], *(c.response for c in cfg["constraints"])]
        elif self.kind == "minimum-energy":
            extra = [c.response for c in cfg["success"]]
            if "closing_spring_energy_J" in self.registry:
                extra.append("closing_spring_energy_J")
        elif self.kind == "montecarlo":
            extra = [*(c.response for c in cfg["success"]), *cfg["histograms"]]
        elif self.kind == "reliability-design":
            extra = [*(c.response for c in cfg["success"]), cfg["objective"]]
        for n in extra:
            if n not in names:
                names.append(n)
        return tuple(names)

    def evaluator(self) -> Any:
        """The default evaluator: simulate the model variant of each design (for a fit,
        its residuals against the measured curves: :mod:`toggledyn.design.fit`)."""
        if self.kind == "fit":
            from toggledyn.design.fit import fit_evaluator

            return fit_evaluator(self)
        return ModelEvaluator(self.model_text, self.model_path.stem, self.operation,
                              self.evaluated_responses,
                              tuple(sorted(self.simulation.items())),
                              tuple(sorted(self.fixed.items())), self.closing_mode,
                              self.relaxation_mode, self.closing_springs)

    def default_store_path(self) -> Path:
        """``STUDY.sqlite`` beside the study file (or in the working directory)."""
        if self.source is not None:
            return self.source.with_suffix(".sqlite")
        return Path(f"{self.name}.sqlite")

    def base_mechanism(self) -> Mechanism:
        """The model with the study's fixed overrides (``[set]``) applied."""
        from toggledyn.design.execute import apply_design, cached_model

        return apply_design(cached_model(self.model_text, self.model_path.stem), self.fixed,
                            closing_mode=self.closing_mode,
                            relaxation_mode=self.relaxation_mode,
                            closing_springs=self.closing_springs)


# =============================================================================== loading
def _keys(table: Any, allowed: set[str], where: str, required: Sequence[str] = ()) -> None:
    if not isinstance(table, Mapping):
        raise StudyError(f"expected a table, got {type(table).__name__} {shown(table)}", where)
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise StudyError(f"unknown key(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(sorted(allowed))}", where)
    missing = [k for k in required if k not in table]
    if missing:
        raise StudyError(f"missing required key(s) {', '.join(missing)}", where)


#: how often (s) a running study commits the designs that finished to its study file
#: (a rerun after an interruption recomputes at most this much work)
COMMIT_INTERVAL_S = 0.5

#: the largest whole number a study setting takes (samples, iterations, seeds)
_MOST = 10**8


def _int(value: Any, where: str, least: int = 1, most: int = _MOST) -> int:
    if (isinstance(value, bool) or not isinstance(value, int) or value < least
            or value > most):
        raise StudyError(f"expected a whole number >= {least} (and at most {most:g}), got "
                         f"{shown(value)}", where)
    return int(value)


def _float(value: Any, where: str) -> float:
    if (isinstance(value, bool) or not isinstance(value, int | float)
            or (isinstance(value, int) and abs(value) > 10**18)
            or not math.isfinite(value)):
        raise StudyError(f"expected a finite number, got {shown(value)}", where)
    if value != 0 and abs(value) < PLAUSIBLE_MIN:
        raise StudyError(f"{shown(value)} is too small to be meant (non-zero and below "
                         f"{PLAUSIBLE_MIN:g}); write 0 or check the exponent", where)
    return float(value)


def _bool(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise StudyError(f"expected true or false (TOML booleans, unquoted), got "
                         f"{shown(value)}", where)
    return value


def _choice(value: Any, choices: Sequence[str], where: str) -> str:
    if not isinstance(value, str) or value not in choices:
        raise StudyError(f"expected one of {', '.join(map(repr, choices))}, got "
                         f"{shown(value)}", where)
    return str(value)


def _str_list(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise StudyError(f"expected a list of names, got {shown(value)}", where)
    return tuple(value)


def _resolve_model(model: Any, base: Path, where: str) -> Path:
    from toggledyn.examples import example_names, example_path

    if not isinstance(model, str) or not model or "\0" in model:
        raise StudyError(f"expected a model file path or a bundled example name, got "
                         f"{shown(model)}", where)
    p = base / model
    try:
        found = p.is_file()
    except (OSError, ValueError):
        found = False
    if found:
        return p
    if model in example_names():
        return example_path(model)
    raise StudyError(f"{shown(model)} is neither a model file (looked in {base}) nor a bundled "
                     f"example; examples are: {', '.join(example_names())}", where)


def path_dimension(mech: Mechanism, path: str) -> str:
    """The unit dimension of the number at ``path`` (for values given with units)."""
    from toggledyn.design.variables import _DIMENSIONS, _element, _split

    if path.startswith("@"):
        return "dimensionless"
    table, name, fld, _sub, idx = _split(path)
    if table == "torsion_springs":
        return {"stiffness": "rotational_stiffness", "preload": "torque",
                "free_angle": "angle"}.get(fld or "", "dimensionless")
    if table == "rotary_dampers" and fld == "damping":
        return "rotational_damping"
    if table == "bodies" and fld == "pose":
        return "angle" if idx == 2 else "length"
    if table == "operations" and fld in ("theta0", "omega0", "offset"):
        op = _element(mech, table, name, path)
        sliding = isinstance(mech.joint(op.coordinate), Prismatic)
        return {("theta0", False): "angle", ("offset", False): "angle",
                ("omega0", False): "angular_velocity", ("theta0", True): "length",
                ("offset", True): "length", ("omega0", True): "velocity"}[(fld, sliding)]
    if table == "hard_stops" and fld in ("min", "max"):
        stop = _element(mech, table, name, path)
        out = stop.output
        angular = out.endswith(".angle")
        if out == "theta":
            angular = isinstance(mech.joint(mech.operation().coordinate), Revolute)
        elif out.startswith("joint.") and out.endswith(".coordinate"):
            try:
                angular = isinstance(mech.joint(out.split(".")[1]), Revolute)
            except KeyError:
                angular = False
        return "angle" if angular else "length"
    return _DIMENSIONS.get(fld or table, "dimensionless")


def _nominal(mech: Mechanism, path: str, where: str) -> float:
    from toggledyn.design.variables import get_value

    if path.startswith("@"):
        if path not in PSEUDO_VARIABLES:
            raise StudyError(f"unknown pseudo-variable {path!r}; known: "
                             f"{', '.join(PSEUDO_VARIABLES)}", where)
        return 1.0
    try:
        return get_value(mech, path)
    except ModelError as exc:
        raise StudyError(str(exc), where) from None


def _display_unit(unit: Any, dim: str, where: str) -> tuple[str, float]:
    if unit is None:
        if dim == "angle":
            return "deg", math.pi / 180.0
        return SI_UNITS.get(dim, ""), 1.0
    if not isinstance(unit, str):
        raise StudyError(f"expected a unit such as 'kN/m', got {shown(unit)}", where)
    if unit.strip() in ("", "1"):
        if dim != "dimensionless":
            raise StudyError(f"a {dim.replace('_', ' ')} needs a display unit such as "
                             f"'{SI_UNITS.get(dim, '')}' (or no unit key: SI), got "
                             f"{shown(unit)}", where)
        return "", 1.0
    return unit, to_si(f"1 {unit}", dim, where)


def _quantity(value: Any, dim: str, where: str, *, nominal: float | None = None,
              allow_percent: bool = False) -> float:
    """A number or a quantity with units (SI); with ``allow_percent`` "5%" is that share
    of |nominal|."""
    if allow_percent and isinstance(value, str) and value.strip().endswith("%"):
        pct = plain_number(value.strip()[:-1])
        if pct is None or not 0 <= pct <= 1000:
            raise StudyError(f"cannot read the percentage {shown(value)}; write e.g. '5%' "
                             "(0 to 1000)", where)
        return abs(nominal or 0.0) * pct / 100.0
    try:
        return to_si(value, dim, where)
    except ModelError as exc:
        raise StudyError(str(exc).removeprefix(f"{where}: "), where) from None


def _criteria(raw: Any, registry: Mapping[str, tuple[str, str]], where: str,
              *, default_min: bool = True) -> tuple[Criterion, ...]:
    """``"closed"`` (true), a list of names, or tables ``{response, min, max, scale}``."""
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise StudyError("give at least one response", where)
    out = []
    for k, it in enumerate(items):
        w = f"{where}[{k}]"
        if isinstance(it, str):
            _check_response(it, registry, w)
            out.append(Criterion(it, min=0.5 if default_min else None))
            continue
        _keys(it, {"response", "min", "max", "scale"}, w, ("response",))
        name = it["response"]
        _check_response(name, registry, w)
        dim = _UNIT_DIMENSION.get(registry[name][0], "dimensionless")
        lo = None if "min" not in it else _quantity(it["min"], dim, f"{w}.min")
        hi = None if "max" not in it else _quantity(it["max"], dim, f"{w}.max")
        if lo is None and hi is None:
            raise StudyError("give min, max or both", w)
        if lo is not None and hi is not None and not lo <= hi:
            raise StudyError(f"min {lo:g} is above max {hi:g}", w)
        sc = None if "scale" not in it else _quantity(it["scale"], dim, f"{w}.scale")
        if sc is not None and not sc > 0:
            raise StudyError(f"scale must be > 0, got {sc!r}", f"{w}.scale")
        out.append(Criterion(name, lo, hi, sc))
    return tuple(out)


def set_values(raw: Any, mech: Mechanism, where: str) -> dict[str, float]:
    """A ``set`` table (model path = value, with units) in SI, every path and unit
    checked against ``mech``; errors name ``where`` and the path."""
    if not isinstance(raw, Mapping):
        raise StudyError("expected a table of path = value", where)
    fixed: dict[str, float] = {}
    for path, v in raw.items():
        w = f"{where}.{shown(path)[1:-1]}"
        _nominal(mech, path, w)
        try:
            dim = path_dimension(mech, path)
        except ModelError as exc:
            raise StudyError(str(exc), w) from None
        fixed[path] = _quantity(v, dim, w)
    return fixed


def fd_pairs(u: np.ndarray, h: float, central: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """The finite-difference stencil in the unit box: per coordinate j the pair of
    points whose difference in j gives the derivative — central (u ± h) where both lie
    inside [0, 1], else one-sided inwards."""
    n = len(u)
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        if central and u[j] - h >= 0.0 and u[j] + h <= 1.0:
            pairs.append((u - e, u + e))
        elif u[j] + h <= 1.0:
            pairs.append((u, u + e))
        else:
            pairs.append((u - e, u))
    return pairs


def _check_response(name: Any, registry: Mapping[str, tuple[str, str]], where: str) -> None:
    if not isinstance(name, str) or name not in registry:
        raise StudyError(f"unknown response {shown(name)}; known: {', '.join(registry)}",
                         where)


def _distribution(t: Mapping[str, Any], dim: str, nominal: float, where: str) -> Distribution:
    kind = _choice(t.get("distribution"), ("normal", "uniform", "tolerance"),
                   f"{where}.distribution")
    allowed = {"normal": {"mean", "sd"}, "uniform": {"lower", "upper"},
               "tolerance": {"nominal", "tolerance", "shape", "sigmas"}}[kind]
    extra = sorted(set(t) & (_DIST_KEYS - allowed - {"distribution", "unit", "mode",
                                                     "springs"}))
    if extra:
        raise StudyError(f"key(s) {', '.join(extra)} do not apply to a {kind} distribution; "
                         f"it takes {', '.join(sorted(allowed))}", where)
    if kind == "normal":
        mean = _quantity(t["mean"], dim, f"{where}.mean") if "mean" in t else nominal
        if "sd" not in t:
            raise StudyError("a normal distribution needs sd (a value, or a percentage of "
                             "the mean such as '2%')", where)
        sd = _quantity(t["sd"], dim, f"{where}.sd", nominal=mean, allow_percent=True)
        if sd < 0:
            raise StudyError(f"sd must be >= 0, got {sd:g}", f"{where}.sd")
        return Distribution("normal", mean, sd)
    if kind == "uniform":
        if "lower" not in t or "upper" not in t:
            raise StudyError("a uniform distribution needs lower and upper", where)
        lo = _quantity(t["lower"], dim, f"{where}.lower")
        hi = _quantity(t["upper"], dim, f"{where}.upper")
        if not lo <= hi:
            raise StudyError(f"lower {lo:g} is above upper {hi:g}", where)
        return Distribution("uniform", lo, hi)
    nom = _quantity(t["nominal"], dim, f"{where}.nominal") if "nominal" in t else nominal
    if "tolerance" not in t:
        raise StudyError("a tolerance distribution needs tolerance (± value, or a "
                         "percentage of the nominal such as '5%')", where)
    tol = _quantity(t["tolerance"], dim, f"{where}.tolerance", nominal=nom, allow_percent=True)
    if tol < 0:
        raise StudyError(f"tolerance must be >= 0, got {tol:g}", f"{where}.tolerance")
    shape = _choice(t.get("shape", "uniform"), ("uniform", "normal"), f"{where}.shape")
    sigmas = _float(t.get("sigmas", 3.0), f"{where}.sigmas")
    if not sigmas > 0:
        raise StudyError("sigmas must be > 0", f"{where}.sigmas")
    return Distribution("tolerance", nom, tol, shape, sigmas)


def _check_variant(mech: Mechanism, design: Mapping[str, float], where: str, ev: Any) -> None:
    from toggledyn.design.execute import apply_design

    try:
        apply_design(mech, design, closing_mode=ev["closing_mode"],
                     relaxation_mode=ev["relaxation_mode"],
                     closing_springs=ev["closing_springs"])
    except ModelError as exc:
        shown = ", ".join(f"{k} = {v:g}" for k, v in design.items())
        raise StudyError(f"the model is invalid at {shown}: {exc}", where) from None


def _variables(raw: Any, kind: str, mech: Mechanism, where: str,
               ev: Mapping[str, Any]) -> list[Variable]:
    if raw is None:
        return []
    if kind == "minimum-energy":
        raise StudyError("a minimum-energy study has no [[variables]]: it scales the closing "
                         "springs (see [minimum_energy])", where)
    if not isinstance(raw, list):
        raise StudyError("expected an array of tables [[variables]]", where)
    out: list[Variable] = []
    seen: set[str] = set()
    for k, t in enumerate(raw):
        w = f"{where}[{k}]"
        _keys(t, _VAR_KEYS[kind], w, ("path",))
        path = t["path"]
        if not isinstance(path, str):
            raise StudyError(f"expected a model path such as 'springs.drive.stiffness', got "
                             f"{shown(path)}", f"{w}.path")
        w = f"{w} ({shown(path)[1:-1]})"
        if path in seen:
            raise StudyError("variable given twice", w)
        seen.add(path)
        nominal = _nominal(mech, path, w)
        try:
            dim = path_dimension(mech, path)
        except ModelError as exc:
            raise StudyError(str(exc), w) from None
        unit, scale = _display_unit(t.get("unit"), dim, f"{w}.unit")
        kw: dict[str, Any] = {}

        def q(key: str, _t: Mapping[str, Any] = t, _w: str = w, _d: str = dim) -> float:
            return _quantity(_t[key], _d, f"{_w}.{key}")

        if kind in ("sweep", "optimize", "fit", "reliability-design"):
            if "lower" in t:
                kw["lower"] = q("lower")
            if "upper" in t:
                kw["upper"] = q("upper")
            if ("lower" in kw) != ("upper" in kw):
                raise StudyError("give both lower and upper", w)
            if "lower" in kw and not kw["lower"] < kw["upper"]:
                raise StudyError(f"lower {kw['lower']:g} must be below upper {kw['upper']:g} "
                                 f"({SI_UNITS.get(dim, '')})", w)
        if kind == "sweep":
            if "values" in t:
                if "lower" in kw or "n" in t:
                    raise StudyError("give values, or lower/upper/n, not both", w)
                vals = t["values"]
                if not isinstance(vals, list) or not vals:
                    raise StudyError("values must be a non-empty list", f"{w}.values")
                kw["values"] = tuple(_quantity(v, dim, f"{w}.values[{i}]")
                                     for i, v in enumerate(vals))
            elif "lower" not in kw:
                raise StudyError("a sweep variable needs lower and upper (and n), or values", w)
            if "n" in t:
                kw["n"] = _int(t["n"], f"{w}.n", 2)
        elif kind == "reliability-design" and "lower" not in kw:
            raise StudyError("the design variable needs lower and upper bounds", w)
        elif kind in ("optimize", "fit"):
            if "lower" not in kw:
                what = "an optimization variable" if kind == "optimize" else "a fit parameter"
                raise StudyError(f"{what} needs lower and upper bounds", w)
            start = q("start") if "start" in t else nominal
            if not kw["lower"] <= start <= kw["upper"]:
                raise StudyError(f"the start {start:g} lies outside the bounds [{kw['lower']:g}, "
                                 f"{kw['upper']:g}] ({SI_UNITS.get(dim, '')}); give start "
                                 "inside them", w)
            kw["start"] = start
        elif kind == "sensitivity":
            kw["value"] = q("value") if "value" in t else nominal
            if "step" in t:
                kw["step"] = q("step")
                if not kw["step"] > 0:
                    raise StudyError("step must be > 0", f"{w}.step")
        elif kind == "montecarlo":
            kw["distribution"] = _distribution(t, dim, nominal, w)
        v = Variable(path, dim, nominal, unit=unit, scale=scale, **kw)
        for bound in (v.lower, v.upper):
            if bound is not None:
                _check_variant(mech, {path: bound}, w, ev)
        if v.values:
            for x in v.values:
                _check_variant(mech, {path: x}, w, ev)
        out.append(v)
    return out


def load_study(path: str | Path, *, registry: Mapping[str, tuple[str, str]] | None = None
               ) -> Study:
    """Read and check the study file ``path`` (TOML).

    ``registry``: response name → (unit, description) known to the evaluator (default
    :data:`toggledyn.design.responses.RESPONSES`).
    """
    from toggledyn.model.loader import read_toml

    p = Path(path)
    data = read_toml(p, "study file", StudyError)
    return study_from_dict(data, base_dir=p.parent, source=p, registry=registry)


def study_from_dict(data: Mapping[str, Any], *, base_dir: str | Path | None = None,
                    source: str | Path | None = None,
                    registry: Mapping[str, tuple[str, str]] | None = None) -> Study:
    """Check a parsed study file and return the :class:`Study`.

    ``base_dir``: directory a relative model path is taken from (default: the working
    directory); ``source``: the study file (names the default study store).
    """
    from toggledyn.design.responses import OPTIONS, RESPONSES

    registry = RESPONSES if registry is None else registry
    src = Path(source) if source is not None else None
    where = str(src) if src is not None else "study"
    _keys(data, _TOP_KEYS, where, ("kind", "model"))
    ver = data.get("schema_version", SCHEMA_VERSION)
    if isinstance(ver, bool) or ver != SCHEMA_VERSION:
        raise StudyError(f"schema_version {shown(ver)} is not supported; this toggledyn reads "
                         f"version {SCHEMA_VERSION}", f"{where}: schema_version")
    kind = _choice(data["kind"], KINDS, f"{where}: kind")
    for table in _KIND_TABLE.values():
        if table in data and table != _KIND_TABLE[kind]:
            owner = next(k for k, v in _KIND_TABLE.items() if v == table)
            raise StudyError(f"table [{table}] belongs to kind {owner!r}; this study is kind "
                             f"{kind!r} (its settings go in [{_KIND_TABLE[kind]}])", where)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    model_path = _resolve_model(data["model"], base, f"{where}: model")
    from toggledyn.model.loader import read_text_file

    model_text = read_text_file(model_path, "model file", StudyError)
    from toggledyn.design.execute import cached_model

    model = cached_model(model_text, model_path.stem)
    name = data.get("name", src.stem if src is not None else model.name)
    if not isinstance(name, str):
        raise StudyError(f"expected a text, got {shown(name)}", f"{where}: name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError(f"expected a text, got {shown(description)}", f"{where}: description")
    operation = data.get("operation")
    if operation is not None:
        if not isinstance(operation, str):
            raise StudyError(f"expected an operation name, got {shown(operation)}",
                             f"{where}: operation")
        try:
            model.operation(operation)
        except ModelError as exc:
            raise StudyError(str(exc), f"{where}: operation") from None

    responses = _str_list(data.get("responses", []), f"{where}: responses")
    for r in responses:
        _check_response(r, registry, f"{where}: responses")

    # simulation options
    sim_raw = data.get("simulation", {})
    _keys(sim_raw, set(OPTIONS), f"{where}: [simulation]")
    simulation: dict[str, Any] = {}
    for k, v in sim_raw.items():
        dim = OPTIONS[k][0]
        simulation[k] = (v if dim not in DIMENSIONS
                         else _quantity(v, dim, f"{where}: simulation.{k}"))
    if "friction" in simulation:
        _choice(simulation["friction"], ("coupled", "lagged", "off"),
                f"{where}: simulation.friction")
    if "method" in simulation:
        _choice(simulation["method"], ("adaptive", "rk4"), f"{where}: simulation.method")
    if "engine" in simulation:
        _choice(simulation["engine"], ("auto", "tabulated", "coupled"),
                f"{where}: simulation.engine")
    for k, (lo, hi, unit) in _SIMULATION_RANGES.items():
        if k in simulation and not lo <= simulation[k] <= hi:
            raise StudyError(f"{k} must lie in [{lo:g}, {hi:g}]{unit}, got {simulation[k]:g}"
                             f"{unit}", f"{where}: simulation.{k}")

    # closing springs
    closing = data.get("closing", {})
    _keys(closing, {"springs", "mode", "relaxation_mode"}, f"{where}: [closing]")
    kind_table = data.get(_KIND_TABLE[kind], {})
    ev: dict[str, Any] = {
        "closing_springs": (_str_list(closing["springs"], f"{where}: closing.springs")
                            if "springs" in closing else None),
        "closing_mode": _choice(closing.get("mode", "preload"), _CLOSING_MODES,
                                f"{where}: closing.mode"),
        "relaxation_mode": _choice(closing.get("relaxation_mode", "preload"), _CLOSING_MODES,
                                   f"{where}: closing.relaxation_mode")}
    if kind == "minimum-energy" and isinstance(kind_table, Mapping):
        if "springs" in kind_table:
            ev["closing_springs"] = _str_list(kind_table["springs"],
                                              f"{where}: minimum_energy.springs")
        if "mode" in kind_table:
            ev["closing_mode"] = _choice(kind_table["mode"], _CLOSING_MODES,
                                         f"{where}: minimum_energy.mode")
    if kind in ("montecarlo", "reliability-design") and isinstance(kind_table, Mapping):
        rel = kind_table.get("spring_relaxation")
        if isinstance(rel, Mapping) and "mode" in rel:
            ev["relaxation_mode"] = _choice(
                rel["mode"], _CLOSING_MODES,
                f"{where}: {_KIND_TABLE[kind]}.spring_relaxation.mode")

    # fixed overrides
    fixed = set_values(data.get("set", {}), model, f"{where}: set")
    if fixed:
        _check_variant(model, fixed, f"{where}: [set]", ev)
    from toggledyn.design.execute import apply_design

    base_mech = apply_design(model, fixed, closing_mode=ev["closing_mode"],
                             relaxation_mode=ev["relaxation_mode"],
                             closing_springs=ev["closing_springs"])

    vkey = "parameters" if kind == "fit" else "variables"
    for key in ({"variables"} if kind == "fit" else {"parameters", "measured"}):
        if key in data:
            raise StudyError(f"[[{key}]] belongs to kind 'fit' (its parameters are "
                             "[[parameters]], its curves [[measured]])" if key != "variables"
                             else "a fit study names its unknowns in [[parameters]], not "
                             "[[variables]]", where)
    variables = _variables(data.get(vkey), kind, base_mech, f"{where}: {vkey}", ev)
    if kind == "fit":
        from toggledyn.design.fit import fit_config

        config = fit_config(data, base, variables, base_mech, simulation, ev, operation,
                            where)
    else:
        config = _kind_config(kind, kind_table, variables, registry, base_mech, ev,
                              f"{where}: [{_KIND_TABLE[kind]}]")
    if kind == "montecarlo":
        variables = variables + config.pop("drift_variables")
    if kind in ("sweep", "sensitivity", "optimize", "fit", "reliability-design") \
            and not variables:
        raise StudyError(f"a {kind} study needs at least one [[{vkey}]] entry", where)
    if kind == "montecarlo" and not variables:
        raise StudyError("a montecarlo study needs [[variables]] with distributions, or "
                         "[montecarlo.friction_growth] / [montecarlo.spring_relaxation]", where)
    if kind == "sweep" and not responses:
        raise StudyError("a sweep needs responses = [...]", where)
    if kind == "sensitivity" and not responses:
        raise StudyError("a sensitivity study needs responses = [...]", where)

    definition = {
        "schema_version": SCHEMA_VERSION, "kind": kind,
        "model": {"name": model_path.stem,
                  "sha256": hashlib.sha256(model_text.encode()).hexdigest()},
        "operation": operation, "responses": list(responses),
        "variables": [v.as_dict() for v in variables], "set": fixed,
        "simulation": simulation,
        "closing": {"springs": None if ev["closing_springs"] is None
                    else list(ev["closing_springs"]),
                    "mode": ev["closing_mode"], "relaxation_mode": ev["relaxation_mode"]},
        "config": _config_json(config)}
    digest = hashlib.sha256(json.dumps(definition, sort_keys=True, default=str).encode())
    study = Study(kind, name, src, str(data["model"]), model_path, model_text, operation,
                  responses, tuple(variables), fixed, simulation, ev["closing_mode"],
                  ev["relaxation_mode"], ev["closing_springs"], config, registry, definition,
                  digest.hexdigest(), description)
    for r in study.evaluated_responses:
        _check_response(r, registry, where)
    return study


def _config_json(config: Mapping[str, Any]) -> dict[str, Any]:
    if "inputs" in config and "target" in config:  # reliability-design
        from toggledyn.design.reliability_study import config_json

        return config_json(config)
    out: dict[str, Any] = {}
    for k, v in config.items():
        if isinstance(v, tuple) and v and hasattr(v[0], "as_dict"):
            out[k] = [c.as_dict() for c in v]
        elif isinstance(v, tuple):
            out[k] = list(v)
        else:
            out[k] = v
    return out


def _kind_config(kind: str, t: Any, variables: list[Variable],
                 registry: Mapping[str, tuple[str, str]], mech: Mechanism,
                 ev: Mapping[str, Any], where: str) -> dict[str, Any]:
    if kind == "sweep":
        _keys(t, {"method", "n", "seed"}, where)
        method = _choice(t.get("method", "grid"), ("grid", "lhs"), f"{where}.method")
        cfg: dict[str, Any] = {"method": method, "seed": t.get("seed", 0),
                               "n": None if "n" not in t else _int(t["n"], f"{where}.n")}
        _int(cfg["seed"], f"{where}.seed", 0)
        if method == "lhs":
            if cfg["n"] is None:
                raise StudyError("Latin-hypercube sampling needs n (samples)", where)
            for v in variables:
                if v.values is not None or v.n is not None or v.lower is None:
                    raise StudyError(f"variable {v.path}: Latin-hypercube sampling takes "
                                     "lower and upper only (no n or values)", where)
        else:
            size = 1
            for v in variables:
                size *= len(v.values) if v.values else (v.n or cfg["n"] or 11)
            if size > 1_000_000:
                raise StudyError(f"the grid has {size} designs; use method = 'lhs'", where)
        return cfg
    if kind == "sensitivity":
        _keys(t, {"step"}, where)
        step = _float(t.get("step", 1e-3), f"{where}.step")
        if not 0 < step < 0.5:
            raise StudyError(f"the relative step must lie in (0, 0.5), got {step!r}",
                             f"{where}.step")
        for v in variables:
            if v.step is None and v.value == 0:
                raise StudyError(f"variable {v.path} has the base value 0, so a relative step "
                                 "is zero: give it an absolute step", where)
        return {"step": step}
    if kind == "optimize":
        _keys(t, {"objective", "sense", "method", "constraints", "maxiter", "tol", "fd_step",
                  "fd_scheme", "seed", "popsize", "polish", "active_tol", "active_rtol",
                  "feasibility_tol",
                  "rhobeg"}, where, ("objective",))
        _check_response(t["objective"], registry, f"{where}.objective")
        cons = (() if "constraints" not in t or t["constraints"] == []
                else _criteria(t["constraints"], registry, f"{where}.constraints"))
        method = _choice(t.get("method", "SLSQP"), _OPT_METHODS, f"{where}.method")
        cfg = {"objective": t["objective"],
               "sense": _choice(t.get("sense", "min"), ("min", "max"), f"{where}.sense"),
               "method": method, "constraints": cons,
               "maxiter": _int(t.get("maxiter", 100 if method != "differential_evolution"
                                     else 30), f"{where}.maxiter"),
               "tol": _float(t.get("tol", 1e-6), f"{where}.tol"),
               "fd_step": _float(t.get("fd_step", 1e-3), f"{where}.fd_step"),
               "fd_scheme": _choice(t.get("fd_scheme", "central"), ("central", "forward"),
                                    f"{where}.fd_scheme"),
               "seed": _int(t.get("seed", 0), f"{where}.seed", 0),
               "popsize": _int(t.get("popsize", 8), f"{where}.popsize"),
               "polish": _bool(t.get("polish", False), f"{where}.polish"),
               "active_tol": _float(t.get("active_tol", 1e-3), f"{where}.active_tol"),
               "active_rtol": _float(t.get("active_rtol", 1e-2), f"{where}.active_rtol"),
               "feasibility_tol": _float(t.get("feasibility_tol", 1e-6),
                                         f"{where}.feasibility_tol"),
               "rhobeg": _float(t.get("rhobeg", 0.1), f"{where}.rhobeg")}
        if not 0 < cfg["fd_step"] < 0.5:
            raise StudyError("fd_step (a share of each variable's range) must lie in "
                             "(0, 0.5)", f"{where}.fd_step")
        return cfg
    if kind == "minimum-energy":
        _keys(t, {"lower", "upper", "tol", "success", "mode", "springs", "points_per_round"},
              where)
        lo = _float(t.get("lower", 0.1), f"{where}.lower")
        hi = _float(t.get("upper", 1.0), f"{where}.upper")
        if not 0 < lo < hi:
            raise StudyError(f"the factor bounds need 0 < lower < upper, got lower = {lo!r}, "
                             f"upper = {hi!r}", where)
        tol = _float(t.get("tol", 1e-3), f"{where}.tol")
        if not 0 < tol < hi - lo:
            raise StudyError(f"tol must be > 0 and below upper − lower, got {tol!r}",
                             f"{where}.tol")
        success = _criteria(t.get("success", "closed"), registry, f"{where}.success")
        for f in (lo, hi):
            _check_variant(mech, {"@closing_energy": f}, where, ev)
        return {"lower": lo, "upper": hi, "tol": tol, "success": success,
                "points_per_round": _int(t.get("points_per_round", 1),
                                         f"{where}.points_per_round")}
    if kind == "reliability-design":
        from toggledyn.design.reliability_study import reliability_config

        return reliability_config(t, variables, registry, mech, ev, where)
    # montecarlo
    _keys(t, {"n", "seed", "confidence", "success", "histograms", "errors", "ci",
              "friction_growth", "spring_relaxation"}, where, ("n",))
    conf = _float(t.get("confidence", 0.95), f"{where}.confidence")
    if not 0 < conf < 1:
        raise StudyError(f"confidence must lie in (0, 1), got {conf!r}", f"{where}.confidence")
    success = _criteria(t.get("success", "closed"), registry, f"{where}.success")
    hist = _str_list(t.get("histograms", []), f"{where}.histograms")
    for h in hist:
        _check_response(h, registry, f"{where}.histograms")
    drift: list[Variable] = []
    for key, pseudo in (("friction_growth", "@friction"), ("spring_relaxation", "@relaxation")):
        if key not in t:
            continue
        sub = t[key]
        w = f"{where}.{key}"
        allowed = _DIST_KEYS - {"unit"} | ({"mode"} if key == "spring_relaxation" else set())
        _keys(sub, allowed, w, ("distribution",))
        if any(v.path == pseudo for v in variables):
            raise StudyError(f"{pseudo} is also given in [[variables]]", w)
        d = _distribution(sub, "dimensionless", 1.0, w)
        _check_variant(mech, {pseudo: 1.0}, w, ev)
        drift.append(Variable(pseudo, "dimensionless", 1.0, distribution=d))
    return {"n": _int(t["n"], f"{where}.n"), "seed": _int(t.get("seed", 0), f"{where}.seed", 0),
            "confidence": conf, "success": success, "histograms": hist,
            "errors": _choice(t.get("errors", "fail"), ("fail", "exclude"), f"{where}.errors"),
            "ci": _choice(t.get("ci", "clopper-pearson"), ("clopper-pearson", "wilson"),
                          f"{where}.ci"),
            "drift_variables": drift}


# =============================================================================== running
@dataclass(frozen=True)
class Record:
    """One evaluated design: ``index`` in the study (sample or evaluation order),
    ``inputs`` (variable → SI value), ``responses`` (name → SI value), ``status``
    ``"ok"`` / ``"failed"`` with ``error``; ``reused``: taken from the study file."""

    index: int
    key: str
    inputs: dict[str, float]
    responses: dict[str, float]
    status: str
    error: str | None = None
    elapsed_s: float = 0.0
    reused: bool = False
    engine: str = ""  # the engine that computed it (execute.Outcome.engine)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def get(self, name: str) -> float:
        """Response ``name`` (NaN for a failed design)."""
        return self.responses.get(name, math.nan)

    def as_dict(self) -> dict[str, Any]:
        return {"index": self.index, "key": self.key, "inputs": dict(self.inputs),
                "responses": dict(self.responses), "status": self.status,
                "error": self.error, "elapsed_s": self.elapsed_s, "engine": self.engine}


def _round(x: float) -> float:
    """The design value as evaluated and keyed: 12 significant digits."""
    return float(f"{float(x):.12g}")


class _Session:
    """Evaluates designs for one study run: memo, study file, runner, progress, limit."""

    def __init__(self, study: Study, runner: Runner, store: StudyStore | None,
                 progress: bool, limit: int | None) -> None:
        self.study = study
        self.runner = runner
        self.store = store
        self.limit = limit
        self.evaluated = 0
        self.reused = 0
        self.memo: dict[str, Record] = {}
        self.order: list[Record] = []  # every distinct design, in first-request order
        self._bar: Any = None
        if progress:
            from tqdm import tqdm

            self._bar = tqdm(total=None, unit="design", desc=study.name, file=sys.stderr,
                             dynamic_ncols=True, leave=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()

    def set_total(self, n: int) -> None:
        if self._bar is not None:
            self._bar.total = n
            self._bar.refresh()

    def key(self, ident: Any) -> str:
        text = self.study.definition_hash + "|" + json.dumps(ident, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:32]

    def evaluate(self, items: Sequence[tuple[Any, int | None, Mapping[str, float]]]
                 ) -> list[Record]:
        """Evaluate ``(ident, index, design)`` items; each distinct design once.

        ``index`` is the design's place in the study (sample index), or None to number
        designs in the order they are first evaluated (optimizers, searches).  Designs
        already evaluated in this run or finished in the study file are not recomputed.
        Raises :class:`_LimitReachedError` after storing what finished when the run's
        evaluation limit is hit.
        """
        keyed = [(self.key(ident), idx, {k: float(v) for k, v in d.items()})
                 for ident, idx, d in items]
        missing = [k for k, _, _ in keyed if k not in self.memo]
        stored = self.store.get_many(set(missing)) if self.store is not None and missing else {}
        pending: dict[str, tuple[int | None, dict[str, float]]] = {}
        for k, idx, d in keyed:
            if k in self.memo or k in pending:
                continue
            row = stored.get(k)
            if row is not None:
                self._remember(Record(self._index(idx), k, row.inputs or d, row.responses,
                                      row.status, row.error, row.elapsed_s, reused=True,
                                      engine=row.engine))
                self.reused += 1
                if self._bar is not None:
                    self._bar.update(1)
            else:
                pending[k] = (idx, d)
        todo = list(pending.items())
        hit_limit = False
        if self.limit is not None and len(todo) > self.limit - self.evaluated:
            todo = todo[:max(0, self.limit - self.evaluated)]
            hit_limit = True
        rows: list[Row] = []  # finished, not yet committed
        flushed = time.monotonic()
        try:
            for outcomes in self.runner.map([(k, d) for k, (_, d) in todo]):
                for o in outcomes:
                    idx, d = pending[o.key]
                    rec = Record(self._index(idx), o.key, d, o.responses, o.status, o.error,
                                 o.elapsed_s, engine=o.engine)
                    rows.append(Row(o.key, rec.index, d, o.responses, o.status, o.error,
                                    o.elapsed_s, engine=o.engine))
                    self._remember(rec)
                    self.evaluated += 1
                # one transaction per COMMIT_INTERVAL_S of work, not per design (a commit
                # costs about as much as a fast design); what finished is committed
                # below whatever ends the loop
                if self.store is not None and time.monotonic() - flushed >= COMMIT_INTERVAL_S:
                    batch, rows = rows, []  # a batch that fails to commit is not retried
                    self.store.put_many(batch)
                    flushed = time.monotonic()
                if self._bar is not None:
                    self._bar.update(len(outcomes))
        finally:
            if self.store is not None and rows:
                batch, rows = rows, []
                self.store.put_many(batch)
        if hit_limit:
            raise _LimitReachedError
        return [self.memo[k] for k, _, _ in keyed]

    def _index(self, idx: int | None) -> int:
        return len(self.order) if idx is None else idx

    def _remember(self, rec: Record) -> None:
        self.memo[rec.key] = rec
        self.order.append(rec)


@dataclass
class StudyResult:
    """The outcome of :func:`run_study`.

    ``records``: the designs in study order (sample index for sweeps, sensitivities and
    Monte Carlo; evaluation order for optimization and the minimum-energy search);
    ``summary``: the kind's results (``docs/studies.md``); ``complete``: False when the
    run stopped at its evaluation limit (rerun to continue); ``evaluated``: designs
    simulated in this run, ``reused``: taken from the study file.
    """

    study: Study
    records: list[Record]
    summary: dict[str, Any]
    complete: bool
    evaluated: int
    reused: int
    elapsed_s: float
    store: str | None = None
    runner: str = ""

    @property
    def failed(self) -> list[Record]:
        """Designs whose evaluation raised an error."""
        return [r for r in self.records if not r.ok]

    @property
    def engines(self) -> dict[str, int]:
        """How many designs each engine computed (its label → count; designs whose
        evaluator names no engine are not counted)."""
        out: dict[str, int] = {}
        for r in self.records:
            if r.engine:
                out[r.engine] = out.get(r.engine, 0) + 1
        return dict(sorted(out.items()))

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (NaN and infinities as null)."""
        s = self.study
        out = _jsonable({
            "study": s.name, "kind": s.kind, "model": s.model, "operation": s.operation,
            "definition_hash": s.definition_hash, "complete": self.complete,
            "designs_total": len(self.records), "evaluated": self.evaluated,
            "reused": self.reused, "failed": len(self.failed),
            "elapsed_s": self.elapsed_s, "store": self.store, "runner": self.runner,
            "variables": [v.as_dict() for v in s.variables],
            "responses": {n: {"unit": s.registry[n][0], "description": s.registry[n][1]}
                          for n in s.evaluated_responses},
            "summary": self.summary, "engines": self.engines,
            "designs": [r.as_dict() for r in self.records]})
        if s.kind == "fit" and "parameters" in self.summary:
            from toggledyn.design.fit import fit_json

            out["fit"] = _jsonable(fit_json(self.summary))
        return out

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), indent=2)


def _jsonable(o: Any) -> Any:
    if isinstance(o, Mapping):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return [_jsonable(v) for v in o.tolist()]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, Criterion):
        return o.as_dict()
    return o


def run_study(study: Study | str | Path, *, evaluator: Evaluator | None = None,
              workers: int | None = None, scheduler: Any = None,
              store: str | Path | StudyStore | None = None, restart: bool = False,
              progress: bool | None = None, limit: int | None = None,
              chunk_size: int | None = None) -> StudyResult:
    """Run a study and return its :class:`StudyResult`.

    Parameters
    ----------
    study: a :class:`Study` or the path of a study file.
    evaluator: design (variable → SI value) → responses (name → float); default
        :meth:`Study.evaluator` (simulate).  Must pickle to run in worker processes.
    workers: local processes (default: every usable core; 1 = in this process).
    scheduler: a Dask scheduler address or ``distributed.Client`` (instead of local
        processes).
    store: the SQLite study file to stream into and resume from (default: none — keep
        results in memory only).
    restart: discard the rows already in the study file (also those of another
        definition, which are otherwise an error).
    progress: show a tqdm progress bar (default: when stderr is a terminal).
    limit: evaluate at most this many new designs, then return an incomplete result
        (a rerun with the same study file continues).
    chunk_size: designs per task sent to a worker.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    if progress is None:
        progress = sys.stderr.isatty()
    t0 = time.perf_counter()
    own_store = store is not None and not isinstance(store, StudyStore)
    st: StudyStore | None
    if store is None or isinstance(store, StudyStore):
        st = store
    else:
        st = StudyStore(store, study.definition_hash, study.definition, restart=restart)
    try:
        runner = Runner(evaluator or study.evaluator(), workers=workers, scheduler=scheduler,
                        chunk_size=chunk_size)
    except BaseException:
        if own_store and st is not None:
            st.close()
        raise
    described = runner.description
    sess = _Session(study, runner, st, bool(progress), limit)
    complete = True
    aborted = True
    try:
        try:
            records, summary = _KINDS[study.kind](sess)
        except _LimitReachedError:
            complete = False
            records = sorted(sess.order, key=lambda r: r.index)
            summary = {"incomplete": True,
                       "message": f"stopped after {sess.evaluated} new designs (limit); rerun "
                                  "with the same study file to continue"}
            partial = _PARTIAL.get(study.kind)
            if partial is not None and records:
                summary.update(partial(sess, records))
        if complete and st is not None:
            st.set_meta("summary", json.dumps(_jsonable(summary), sort_keys=True))
        aborted = False
    finally:
        sess.close()
        runner.close(abort=aborted)
        if own_store and st is not None:
            st.close()
    return StudyResult(study, records, summary, complete, sess.evaluated, sess.reused,
                       time.perf_counter() - t0,
                       None if st is None else str(st.path), described)


# ------------------------------------------------------------------------------ sweep
def sweep_designs(study: Study) -> tuple[list[dict[str, float]], tuple[int, ...] | None]:
    """The designs of a sweep (SI) and the grid shape (None for Latin hypercube)."""
    cfg = study.config
    vs = study.variables
    if cfg["method"] == "lhs":
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=len(vs), seed=np.random.default_rng(cfg["seed"])
                               ).random(cfg["n"])
        return ([{v.path: _round(v.lower + (v.upper - v.lower) * row[j])  # type: ignore[operator]
                  for j, v in enumerate(vs)} for row in u], None)
    axes = []
    for v in vs:
        if v.values is not None:
            axes.append([_round(x) for x in v.values])
        else:
            n = v.n or cfg["n"] or 11
            axes.append([_round(x) for x in np.linspace(v.lower, v.upper, n)])
    grid = np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(vs), -1).T
    return ([{v.path: float(row[j]) for j, v in enumerate(vs)} for row in grid],
            tuple(len(a) for a in axes))


def _response_extremes(study: Study, records: Sequence[Record]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in study.evaluated_responses:
        vals = [(r.get(name), r) for r in records if r.ok and math.isfinite(r.get(name))]
        if not vals:
            out[name] = {"min": None, "max": None}
            continue
        lo = min(vals, key=lambda t: t[0])
        hi = max(vals, key=lambda t: t[0])
        out[name] = {"min": lo[0], "min_at": lo[1].inputs, "max": hi[0], "max_at": hi[1].inputs}
    return out


def _run_sweep(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    study = sess.study
    designs, shape = sweep_designs(study)
    sess.set_total(len(designs))
    ident = [{"i": i, "x": [d[v.path] for v in study.variables]} for i, d in enumerate(designs)]
    recs = sess.evaluate([(ident[i], i, d) for i, d in enumerate(designs)])
    return recs, _sweep_summary(sess, recs, shape)


def _sweep_summary(sess: _Session, recs: Sequence[Record],
                   shape: tuple[int, ...] | None = None) -> dict[str, Any]:
    study = sess.study
    return {"method": study.config["method"], "grid_shape": None if shape is None else
            list(shape), "designs": len(recs), "failed": sum(not r.ok for r in recs),
            "extremes": _response_extremes(study, recs)}


# ------------------------------------------------------------------------------ sensitivity
def _run_sensitivity(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    study = sess.study
    vs = study.variables
    rel = study.config["step"]
    base = {v.path: _round(v.value) for v in vs}  # type: ignore[arg-type]
    items: list[tuple[Any, int, dict[str, float]]] = [({"x": list(base.values())}, 0, base)]
    steps = []
    for j, v in enumerate(vs):
        h = v.step if v.step is not None else rel * abs(base[v.path])
        steps.append(h)
        for s, sign in enumerate((-1.0, 1.0)):
            d = dict(base)
            d[v.path] = _round(base[v.path] + sign * h)
            items.append(({"x": list(d.values())}, 1 + 2 * j + s, d))
    sess.set_total(len(items))
    recs = sess.evaluate(items)
    r0 = recs[0]
    deriv: dict[str, dict[str, float]] = {}
    norm: dict[str, dict[str, float]] = {}
    swing: dict[str, dict[str, list[float]]] = {}
    for name in study.responses:
        deriv[name], norm[name], swing[name] = {}, {}, {}
        f0 = r0.get(name)
        for j, v in enumerate(vs):
            lo, hi = recs[1 + 2 * j], recs[2 + 2 * j]
            x_lo, x_hi = lo.inputs[v.path], hi.inputs[v.path]
            d = (hi.get(name) - lo.get(name)) / (x_hi - x_lo)
            deriv[name][v.path] = d
            x0 = base[v.path]
            norm[name][v.path] = (d * x0 / f0 if math.isfinite(f0) and f0 != 0
                                  and math.isfinite(d) else math.nan)
            swing[name][v.path] = [lo.get(name), hi.get(name)]
    ranking = {n: sorted(norm[n], key=lambda p: -abs(norm[n][p])
                         if math.isfinite(norm[n][p]) else 0.0) for n in norm}
    return recs, {"base": {"inputs": base, "responses": r0.responses, "status": r0.status,
                           "error": r0.error},
                  "relative_step": rel, "steps": {v.path: h for v, h in zip(vs, steps,
                                                                             strict=True)},
                  "derivatives": deriv, "normalized": norm, "swing": swing,
                  "ranking": ranking, "failed": sum(not r.ok for r in recs)}


# ------------------------------------------------------------------------------ optimize
def _run_optimize(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    from scipy import optimize as so

    study = sess.study
    cfg = study.config
    vs = study.variables
    lo = np.array([v.lower for v in vs], dtype=float)
    hi = np.array([v.upper for v in vs], dtype=float)
    n = len(vs)
    cons: tuple[Criterion, ...] = cfg["constraints"]
    sign = 1.0 if cfg["sense"] == "min" else -1.0
    obj_name = cfg["objective"]

    def design(u: np.ndarray) -> dict[str, float]:
        x = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
        return {v.path: _round(x[j]) for j, v in enumerate(vs)}

    def records(us: Sequence[np.ndarray]) -> list[Record]:
        ds = [design(u) for u in us]
        return sess.evaluate([({"x": list(d.values())}, None, d) for d in ds])

    def margins(rec: Record) -> list[float]:
        out: list[float] = []
        for c in cons:
            out.extend(c.margins(rec.get(c.response)))
        return out

    u0 = np.array([(v.start - v.lower) / (v.upper - v.lower) for v in vs])  # type: ignore[operator]
    rec0 = records([u0])[0]
    f0 = rec0.get(obj_name)
    fscale = abs(f0) if math.isfinite(f0) and f0 != 0 else 1.0
    penalty = 1e3

    def fval(rec: Record) -> float:
        f = rec.get(obj_name)
        return sign * f / fscale if math.isfinite(f) else penalty

    def F(u: np.ndarray) -> float:
        return fval(records([np.asarray(u, float)])[0])

    def G(u: np.ndarray) -> np.ndarray:
        return np.array(margins(records([np.asarray(u, float)])[0]))

    h = cfg["fd_step"]
    central = cfg["fd_scheme"] == "central"

    def grads(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Finite-difference gradients of the objective and the constraint margins, all
        perturbed designs evaluated as one batch (central where the bounds allow)."""
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        pairs = fd_pairs(u, h, central)
        recs = records([u, *(p for pair in pairs for p in pair)])
        g_len = len(margins(recs[0]))
        df = np.zeros(n)
        dg = np.zeros((g_len, n))
        for j, (a, b) in enumerate(pairs):
            ra, rb = recs[1 + 2 * j], recs[2 + 2 * j]
            step = b[j] - a[j]
            df[j] = (fval(rb) - fval(ra)) / step
            if g_len:
                dg[:, j] = (np.array(margins(rb)) - np.array(margins(ra))) / step
        return df, dg

    history: list[dict[str, Any]] = []

    def note(u: np.ndarray) -> None:
        rec = records([np.asarray(u, float)])[0]
        m = margins(rec)
        history.append({"iteration": len(history), "objective": rec.get(obj_name),
                        "max_violation": max([0.0, *(-x for x in m)]),
                        "inputs": dict(rec.inputs)})

    def callback(*args: Any, **_: Any) -> None:
        x = args[0] if args else None
        x = getattr(x, "x", x)
        if x is not None:
            note(np.asarray(x, float))

    note(u0)  # iteration 0: the start
    method = cfg["method"]
    bounds = [(0.0, 1.0)] * n
    if method == "SLSQP":
        constraints = ([{"type": "ineq", "fun": G, "jac": lambda u: grads(u)[1]}]
                       if cons else [])
        res = so.minimize(F, u0, jac=lambda u: grads(u)[0], method="SLSQP", bounds=bounds,
                          constraints=constraints, callback=callback,
                          options={"maxiter": cfg["maxiter"], "ftol": cfg["tol"]})
    elif method in ("COBYLA", "COBYQA"):
        if method == "COBYLA":
            constraints = [{"type": "ineq", "fun": G}] if cons else []
            opts = {"maxiter": cfg["maxiter"], "rhobeg": cfg["rhobeg"]}
        else:
            constraints = [so.NonlinearConstraint(G, 0.0, np.inf)] if cons else []
            opts = {"maxiter": cfg["maxiter"], "initial_tr_radius": cfg["rhobeg"]}
        res = so.minimize(F, u0, method=method, bounds=bounds, constraints=constraints,
                          callback=callback, tol=cfg["tol"], options=opts)
    else:
        def Fv(U: np.ndarray) -> np.ndarray:
            U = np.asarray(U, float)
            cols = [U] if U.ndim == 1 else [U[:, s] for s in range(U.shape[1])]
            vals = np.array([fval(r) for r in records(cols)])
            return vals if U.ndim > 1 else vals[0]

        def Gv(U: np.ndarray) -> np.ndarray:
            U = np.asarray(U, float)
            cols = [U] if U.ndim == 1 else [U[:, s] for s in range(U.shape[1])]
            vals = np.array([margins(r) for r in records(cols)]).T
            return vals if U.ndim > 1 else vals[:, 0]

        nlc = [so.NonlinearConstraint(Gv, 0.0, np.inf)] if cons else []
        res = so.differential_evolution(
            Fv, bounds, constraints=nlc, vectorized=True, updating="deferred",
            seed=cfg["seed"], maxiter=cfg["maxiter"], popsize=cfg["popsize"], tol=cfg["tol"],
            polish=cfg["polish"], init="latinhypercube", x0=u0, callback=callback)

    final = records([np.asarray(res.x, float)])[0]
    ftol = cfg["feasibility_tol"]

    def feasible(rec: Record) -> bool:
        return rec.ok and math.isfinite(rec.get(obj_name)) and all(
            m >= -ftol for m in margins(rec))

    candidates = [r for r in sess.order if feasible(r)]
    if feasible(final):
        best = final
    elif candidates:
        best = min(candidates, key=lambda r: sign * r.get(obj_name))
    else:
        best = final
    # a design "next to" the optimum: every variable within active_rtol of its value
    rtol = cfg["active_rtol"]
    near = [r for r in sess.order if r.ok and r is not best and all(
        abs(r.inputs[v.path] - best.inputs[v.path])
        <= rtol * max(abs(best.inputs[v.path]), 1e-300) for v in vs)]
    constraint_rows = []
    for c in cons:
        v = best.get(c.response)
        ms = c.margins(v)
        # active: the margin is (nearly) zero, or a design within active_rtol of the
        # optimum violates it — the optimum sits on its boundary (a yes/no response such
        # as latched has no small margin there: it jumps)
        on_boundary = [r for r in near if any(m < -ftol for m in c.margins(r.get(c.response)))]
        constraint_rows.append({"response": c.response, "min": c.min, "max": c.max,
                                "value": v, "margins": ms, "satisfied": all(
                                    m >= -ftol for m in ms),
                                "active": any(abs(m) <= cfg["active_tol"] for m in ms)
                                or bool(on_boundary),
                                "violated_nearby": len(on_boundary)})
    f_best = best.get(obj_name)
    saving = sign * (f0 - f_best) if math.isfinite(f0) and math.isfinite(f_best) else math.nan
    summary = {
        "method": method, "objective": obj_name, "sense": cfg["sense"],
        "scipy": {"success": bool(res.success), "message": str(res.message),
                  "nit": int(getattr(res, "nit", 0) or 0), "nfev": int(res.nfev)},
        # the optimizer's iterations as its history records them (scipy's nit is 0 or
        # missing for some methods, e.g. COBYLA)
        "iterations": len(history) - 1,
        "start": {"inputs": rec0.inputs, "objective": f0, "responses": rec0.responses,
                  "feasible": feasible(rec0)},
        "optimum": {"inputs": best.inputs, "objective": f_best, "responses": best.responses,
                    "feasible": feasible(best)},
        "constraints": constraint_rows,
        "active_constraints": [r["response"] for r in constraint_rows if r["active"]],
        "saving": saving,
        "saving_pct": 100.0 * saving / abs(f0) if math.isfinite(saving) and f0 != 0
        else math.nan,
        "history": history, "evaluations": len(sess.order),
        "failed": sum(not r.ok for r in sess.order)}
    return list(sess.order), summary


# ------------------------------------------------------------------------------ minimum energy
def _run_minimum_energy(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    from toggledyn.design.search import bracket_boundary

    study = sess.study
    cfg = study.config
    crit: tuple[Criterion, ...] = cfg["success"]

    def ok(rec: Record) -> bool:
        return rec.ok and all(c.satisfied(rec.get(c.response)) for c in crit)

    def many(fs: Sequence[float]) -> list[bool]:
        ds = [{"@closing_energy": _round(f)} for f in fs]
        recs = sess.evaluate([({"x": [d["@closing_energy"]]}, None, d) for d in ds])
        return [ok(r) for r in recs]

    br = bracket_boundary(lambda f: many([f])[0], cfg["lower"], cfg["upper"], cfg["tol"],
                          predicate_many=many, points_per_round=cfg["points_per_round"])
    by_x = {r.inputs["@closing_energy"]: r for r in sess.order}
    r_lo, r_hi = by_x[_round(br.lo_fails)], by_x[_round(br.hi_ok)]
    energy = "closing_spring_energy_J"
    summary = {
        "mode": study.closing_mode,
        "springs": None if study.closing_springs is None else list(study.closing_springs),
        "success": [c.describe() for c in crit],
        "factor": br.hi_ok, "factor_bracket": [br.lo_fails, br.hi_ok],
        "width": br.width, "tolerance": br.tol, "monotone": br.monotone,
        "closing_spring_energy_J": ({"lo_fails": r_lo.get(energy), "hi_ok": r_hi.get(energy)}
                                    if energy in study.evaluated_responses else None),
        "at_lo_fails": {"responses": r_lo.responses, "status": r_lo.status,
                        "error": r_lo.error},
        "at_hi_ok": {"responses": r_hi.responses, "status": r_hi.status},
        "evaluations": [{"factor": r.inputs["@closing_energy"], "success": ok(r),
                         "status": r.status, "error": r.error} for r in sess.order]}
    return list(sess.order), summary


# ------------------------------------------------------------------------------ Monte Carlo
def montecarlo_sample(study: Study, i: int) -> dict[str, float]:
    """Sample ``i`` of a Monte Carlo study (SI): drawn from its own generator, seeded by
    the study seed and ``i``, so it does not depend on batching or on the sample count."""
    rng = np.random.default_rng(np.random.SeedSequence(study.config["seed"], spawn_key=(i,)))
    return {v.path: _round(v.distribution.draw(rng))  # type: ignore[union-attr]
            for v in study.variables}


def _run_montecarlo(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    study = sess.study
    n = study.config["n"]
    sess.set_total(n)
    recs = sess.evaluate([({"i": i}, i, montecarlo_sample(study, i)) for i in range(n)])
    return recs, _mc_summary(sess, recs)


def _mc_summary(sess: _Session, recs: Sequence[Record]) -> dict[str, Any]:
    from scipy.stats import binomtest

    study = sess.study
    cfg = study.config
    crit: tuple[Criterion, ...] = cfg["success"]
    errors = [r for r in recs if not r.ok]
    counted = [r for r in recs if r.ok or cfg["errors"] == "fail"]
    fails = sum(1 for r in counted
                if not (r.ok and all(c.satisfied(r.get(c.response)) for c in crit)))
    n = len(counted)
    if n:
        ci = binomtest(fails, n).proportion_ci(
            confidence_level=cfg["confidence"],
            method="exact" if cfg["ci"] == "clopper-pearson" else "wilson")
        ci_pair = [float(ci.low), float(ci.high)]
    else:
        ci_pair = [math.nan, math.nan]
    stats: dict[str, Any] = {}
    for name in study.evaluated_responses:
        vals = np.array([r.get(name) for r in recs if r.ok])
        vals = vals[np.isfinite(vals)]
        if vals.size == 0:
            stats[name] = {"n": 0}
            continue
        pct = np.percentile(vals, [1, 5, 50, 95, 99])
        stats[name] = {"n": int(vals.size), "mean": float(vals.mean()),
                       # about the first value (shifted data): equal values give 0
                       # exactly, and no cancellation against a large mean
                       "sd": float((vals - vals[0]).std(ddof=1)) if vals.size > 1 else 0.0,
                       "min": float(vals.min()), "max": float(vals.max()),
                       "p01": float(pct[0]), "p05": float(pct[1]), "p50": float(pct[2]),
                       "p95": float(pct[3]), "p99": float(pct[4])}
    return {"samples": len(recs), "counted": n, "failures": fails,
            "errors": len(errors), "errors_counted_as": cfg["errors"],
            "p_fail": fails / n if n else math.nan, "ci": ci_pair,
            "confidence": cfg["confidence"], "ci_method": cfg["ci"],
            "success": [c.describe() for c in crit],
            "histograms": list(cfg["histograms"] or study.responses),
            "statistics": stats,
            "error_messages": sorted({r.error or "" for r in errors})[:10]}


def _run_fit(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    from toggledyn.design.fit import run_fit

    return run_fit(sess)


_KINDS: dict[str, Callable[[_Session], tuple[list[Record], dict[str, Any]]]] = {
    "sweep": _run_sweep, "sensitivity": _run_sensitivity, "optimize": _run_optimize,
    "minimum-energy": _run_minimum_energy, "montecarlo": _run_montecarlo, "fit": _run_fit,
    "reliability-design": lambda sess: _run_reliability(sess)}


def _run_reliability(sess: _Session) -> tuple[list[Record], dict[str, Any]]:
    from toggledyn.design.reliability_study import run_reliability

    return run_reliability(sess)

_PARTIAL: dict[str, Callable[[_Session, Sequence[Record]], dict[str, Any]]] = {
    "sweep": lambda s, r: _sweep_summary(s, r), "montecarlo": _mc_summary}
