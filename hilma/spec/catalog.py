"""Finds named files: suites (`specs/suites/<name>.yaml`) and runner profiles (`runners/<name>.yaml`)."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from hilma.errors import HilmaUserError, choices
from hilma.spec.experiment import Experiment, referenced_suites
from hilma.spec.load import apply_overrides, load_document, load_spec, location, validate_adapter
from hilma.spec.runner import RunnerSpec
from pydantic import TypeAdapter

from hilma.spec.suite import Suite

PROJECT_ROOT = Path(__file__).resolve().parents[2]
_SUITE_ADAPTER: TypeAdapter = TypeAdapter(Suite)


def suite_search_dirs(spec_path: Path | None) -> list[Path]:
    dirs = []
    if spec_path is not None:
        for parent in [spec_path.resolve().parent, *spec_path.resolve().parents]:
            if (parent / "suites").is_dir():
                dirs.append(parent / "suites")
                break
            if (parent / "specs" / "suites").is_dir():
                dirs.append(parent / "specs" / "suites")
                break
    dirs.append(PROJECT_ROOT / "specs" / "suites")
    return list(dict.fromkeys(dirs))


def suite_names(spec_path: Path | None = None) -> list[str]:
    """The suites a name can select: `<dir>/<name>.yaml` in the search dirs, first dir first."""
    names: list[str] = []
    for d in suite_search_dirs(spec_path):
        names += [n for n in sorted(p.stem for p in d.glob("*.yaml")) if n not in names]
    return names


def load_suite(name_or_path: str, spec_path: Path | None = None) -> Suite:
    path = Path(name_or_path)
    if not path.suffix:
        for d in suite_search_dirs(spec_path):
            if (d / f"{name_or_path}.yaml").exists():
                path = d / f"{name_or_path}.yaml"
                break
        else:
            where = ", ".join(str(d) for d in suite_search_dirs(spec_path))
            raise HilmaUserError(f"suite {name_or_path!r} not found in {where}"
                                 + choices(name_or_path, suite_names(spec_path), "suites"))
    data, locations = load_document(path)
    return validate_adapter(_SUITE_ADAPTER, data, locations, str(path))


def load_experiment(path: str | Path, overrides: list[str] | None = None) -> tuple[Experiment, dict[str, Suite]]:
    """Load an experiment and every suite it names."""
    exp = load_spec(Experiment, path, overrides)
    suites = {name: load_suite(name, Path(path)) for name in referenced_suites(exp)}
    return exp, suites


def runner_path(name_or_path: str | None) -> Path | None:
    """The file of a runner profile (a name under runners/, or a path); None for the built-in local one."""
    name_or_path = name_or_path or "local"
    path = Path(name_or_path)
    if not path.suffix:
        path = PROJECT_ROOT / "runners" / f"{name_or_path}.yaml"
        if not path.exists():
            return None if name_or_path == "local" else _missing_runner(name_or_path)
    return path


def load_runner(name_or_path: str | None) -> RunnerSpec:
    path = runner_path(name_or_path)
    return RunnerSpec(name="local") if path is None else load_spec(RunnerSpec, path)


def locator(path: str | Path | None, overrides: list[str] | None = None, default: str = "") -> Callable[[tuple], str]:
    """field path -> `FILE:LINE` of that field in a spec file (or of the nearest enclosing one that is written),
    for problems found after validation (hilma.run.capacity). A list item may be named: ("stages", "c", ...).
    The file is read again only when a line is asked for; `default` answers when there is no file."""

    def where(field: tuple) -> str:
        if path is None:
            return default
        data, locations = load_document(path)
        if overrides:
            data = apply_overrides(data, locations, overrides)
        at, node = [], data
        for part in field:
            if isinstance(node, list) and isinstance(part, str):
                names = [i.get("name") if isinstance(i, dict) else None for i in node]
                part = names.index(part) if part in names else part
            at.append(part)
            node = node[part] if isinstance(node, (dict, list)) and _has(node, part) else None
        return location(locations, tuple(at), str(path))

    return where


def _has(node, part) -> bool:
    return part in node if isinstance(node, dict) else isinstance(part, int) and 0 <= part < len(node)


def _missing_runner(name: str):
    names = sorted({"local", *(p.stem for p in (PROJECT_ROOT / "runners").glob("*.yaml"))})
    raise HilmaUserError(f"runner profile {name!r} not found under {PROJECT_ROOT / 'runners'}"
                         + choices(name, names, "profiles"))
