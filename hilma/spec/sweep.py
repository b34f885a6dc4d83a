"""Sweeps: an experiment's `sweep:` section and `--sweep PATH=VALUES` flags -> a grid of experiments (points).

Syntax. A spec's section maps a field path to the list of values it takes:

    sweep:
      stages.rlpd_planner.seed: [0, 1, 2]
      stages.rlpd_planner.algorithm.bc_weight: [0.4, 1.0]

and `--sweep PATH=VALUES` (repeatable) adds an axis or replaces the section's for that path. VALUES is a YAML
flow list when it starts with `[` (`'stages.x.hidden=[[256, 256], [512, 512]]'`: two points, each a list),
otherwise comma-separated YAML scalars (`seed=0,1,2`). Paths are written as `--set` writes them (list items by
index or by `name`). The grid is the cartesian product of the axes, in their order (the section's first, then
new `--sweep` paths); each point is the spec with its values set, validated like a spec of its own.

A point is named by its axes' short labels (the path's last part, longer where two would clash) and values:
`seed=1,bc_weight=0.4`. An axis whose path ends in `seed` is a seed axis: evaluations are aggregated over it.
"""

from __future__ import annotations

import copy
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from hilma.errors import HilmaUserError
from hilma.spec.experiment import Experiment, sweep_path_problem
from hilma.spec.load import Located, apply_overrides, load_document, set_path, validate
from hilma.spec.yaml_guard import YamlLimitError, compose

SWEEP_SOURCE = "--sweep"
SWEEP_KEY = "sweep"
MAX_POINTS = 256  # a grid is compiled point by point; more is a typo (a product of long axes), not a plan


def format_value(value: Any) -> str:
    """A value as it appears in a point's name: YAML-like scalars, compact JSON for lists and mappings."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


@dataclass(frozen=True)
class Axis:
    """One swept field: its path (as written), its short label in point names, its values."""

    path: str
    values: tuple[Any, ...]
    source: tuple[str, int] = (SWEEP_SOURCE, 0)  # where it is written: the spec's sweep line, or --sweep
    label: str = ""

    @property
    def is_seed(self) -> bool:
        """A seed axis: the values are repetitions of one method, aggregated over."""
        return self.path.rsplit(".", 1)[-1] == "seed"

    @property
    def where(self) -> str:
        file, line = self.source
        return file if file.startswith("--") else f"{file}:{line}: {SWEEP_KEY}"


@dataclass(frozen=True)
class Point:
    """One point of the grid: (axis label, value) for every axis, in axis order."""

    index: int
    values: tuple[tuple[str, Any], ...]

    @property
    def label(self) -> str:
        return label_of(self.values)

    def value(self, label: str) -> Any:
        return dict(self.values)[label]


def label_of(values) -> str:
    return ",".join(f"{k}={format_value(v)}" for k, v in values)


@dataclass(frozen=True)
class Sweep:
    """A spec's grid: the spec itself (with its sweep section), the axes, and every point's experiment."""

    base: Experiment
    axes: tuple[Axis, ...]
    points: tuple[tuple[Point, Experiment], ...]

    @property
    def seed_axes(self) -> tuple[str, ...]:
        return tuple(a.label for a in self.axes if a.is_seed)


# ---------------------------------------------------------------- --sweep PATH=VALUES


def _yaml_value(raw: str, what: str) -> Any:
    try:
        node, loader = compose(raw)
        return None if node is None else loader.construct_document(node)
    except yaml.YAMLError:
        raise HilmaUserError(f"{what}: {raw!r} is not valid YAML") from None
    except YamlLimitError as exc:
        raise HilmaUserError(f"{what}: {exc.message}") from None


def parse_sweep_arg(text: str) -> tuple[str, list[Any]]:
    """`PATH=VALUES` -> (path, values): a YAML flow list if VALUES starts with `[`, else comma-separated YAML
    scalars."""
    if "=" not in text:
        raise HilmaUserError(f"{SWEEP_SOURCE}: {text}: expected PATH=VALUE,VALUE,... or PATH=[VALUE, ...]")
    path, raw = (part.strip() for part in text.split("=", 1))
    what = f"{SWEEP_SOURCE}: {path}"
    if raw.startswith("["):
        values = _yaml_value(raw, what)
        if not isinstance(values, list):
            raise HilmaUserError(f"{what}: {raw!r} is not a YAML list")
    else:
        items = raw.split(",")
        if any(not item.strip() for item in items):
            raise HilmaUserError(f"{what}: {raw!r} has an empty value (VALUE,VALUE,...; a list value is written "
                                 "in a YAML list of points: [[a, b], [c, d]])")
        try:
            values = [_yaml_value(item.strip(), what) for item in items]
        except HilmaUserError as exc:
            raise HilmaUserError(f"{exc.lines[0]} (values are split at commas: write a value with commas in a "
                                 "YAML list of points, PATH=[VALUE, ...])") from None
    return path, values


# ---------------------------------------------------------------- axes and points


def _check_values(path: str, values: list[Any], where: str, flow: bool = True) -> tuple[Any, ...]:
    if not values:
        raise HilmaUserError(f"{where}: {path}: no values")
    seen: list[str] = []
    for v in values:
        key = json.dumps(v, sort_keys=True, default=str)
        if key in seen:
            flat = flow and not isinstance(v, list)
            hint = " (a list value is written as a list of points: [[a, b]])" if flat else ""
            raise HilmaUserError(f"{where}: {path}: value {format_value(v)} appears twice{hint}")
        seen.append(key)
    return tuple(values)


def _labelled(axes: list[Axis]) -> tuple[Axis, ...]:
    """Short labels: each path's last part, with more of the path where two labels would be the same."""
    parts = [[p for p in a.path.split(".") if p] for a in axes]
    k = [1] * len(axes)
    while True:
        labels = [".".join(p[-n:]) for p, n in zip(parts, k)]
        clash = [i for i, lab in enumerate(labels) if labels.count(lab) > 1 and k[i] < len(parts[i])]
        if not clash:
            break
        for i in clash:
            k[i] += 1
    return tuple(Axis(a.path, a.values, a.source, lab) for a, lab in zip(axes, labels))


def sweep_axes(exp: Experiment, locations: Located, path: Path | str, sweep_args: list[str]) -> tuple[Axis, ...]:
    """The spec's sweep section, then the `--sweep` flags (a flag on a path of the section replaces its values)."""
    axes: list[Axis] = []
    for key, values in exp.sweep.items():
        source = locations.get((SWEEP_KEY, key), (str(path), 1))
        where = f"{source[0]}:{source[1]}: {SWEEP_KEY}"
        axes.append(Axis(key, _check_values(key, list(values), where), source))
    flagged: set[str] = set()
    for text in sweep_args:
        key, values = parse_sweep_arg(text)
        if key in flagged:
            raise HilmaUserError(f"{SWEEP_SOURCE}: {key}: given twice (put every value in one flag)")
        flagged.add(key)
        problem = sweep_path_problem(key)
        if problem:
            raise HilmaUserError(f"{SWEEP_SOURCE}: {key}: {problem}")
        raw = text.split("=", 1)[1].strip()
        axis = Axis(key, _check_values(key, values, SWEEP_SOURCE, flow=raw.startswith("[")))
        at = next((i for i, a in enumerate(axes) if a.path == key), None)
        if at is None:
            axes.append(axis)
        else:
            axes[at] = axis
    return _labelled(axes)


def sweep_points(axes: tuple[Axis, ...]) -> list[Point]:
    n = 1
    for a in axes:
        n *= len(a.values)
    if n > MAX_POINTS:
        sizes = " x ".join(str(len(a.values)) for a in axes)
        raise HilmaUserError(f"{axes[0].where}: {axes[0].path}: a sweep of {sizes} = {n:,} points, more than "
                             f"{MAX_POINTS}")
    return [Point(i, tuple((a.label, v) for a, v in zip(axes, combo)))
            for i, combo in enumerate(itertools.product(*(a.values for a in axes)))]


def load_sweep(path: str | Path, overrides: list[str] | None = None, sweep_args: list[str] | None = None) -> Sweep:
    """Load a spec and expand its sweep (section and flags) into one validated experiment per point. A spec
    without a sweep gives a Sweep with no axes (and no points)."""
    data, locations = load_document(path)
    if overrides:
        data = apply_overrides(data, locations, overrides)
    base = validate(Experiment, data, locations, str(path))
    axes = sweep_axes(base, locations, path, list(sweep_args or []))
    set_keys = {o.split("=", 1)[0].strip() for o in overrides or ()}
    for a in axes:
        if a.path in set_keys:
            raise HilmaUserError(f"--set: {a.path}: also swept ({a.where}); set it or sweep it")
    if not axes:
        return Sweep(base, (), ())
    stripped = {k: v for k, v in data.items() if k != SWEEP_KEY}
    stripped_loc = {k: v for k, v in locations.items() if not (k and k[0] == SWEEP_KEY)}
    points = []
    for point in sweep_points(axes):
        d, loc = copy.deepcopy(stripped), dict(stripped_loc)
        for a, (_, value) in zip(axes, point.values):
            set_path(d, loc, a.path, copy.deepcopy(value), source=a.source, what=a.where)
        try:
            exp = validate(Experiment, d, loc, str(path))
        except HilmaUserError as exc:
            raise HilmaUserError([f"{line} (sweep point {point.label})" for line in exc.lines]) from None
        points.append((point, exp))
    return Sweep(base, axes, tuple(points))
