"""A sweep's grid -> one JobGraph: every point compiled as its own experiment, and the jobs merged by hash.

A job whose resolved spec no swept value changes is the same job (same hash) in every point, so it appears
once, under its stage's name, with the hash the unswept spec gives it. A stage whose job differs between
points has one job per distinct hash, named `stage[label=value,...]` by the axes it depends on (an axis it
depends on: changing that axis alone, at some point of the grid, changes the job's hash). Everything
downstream of a swept job (an evaluate stage included) differs per point through its inputs' hashes.
"""

from __future__ import annotations

from typing import Mapping

from hilma.compile.compiler import compile_experiment, smoke_experiment
from hilma.compile.graph import Job, JobGraph, SweepInfo
from hilma.errors import HilmaUserError
from hilma.spec.experiment import referenced_suites
from hilma.spec.hashing import graph_hash
from hilma.spec.suite import Suite
from hilma.spec.sweep import Sweep, format_value, label_of


def sweep_suites(sweep: Sweep) -> list[str]:
    """Every suite a point of the sweep names (a swept domain may name one the spec does not)."""
    names: list[str] = []
    for _, exp in sweep.points:
        names += [n for n in referenced_suites(exp) if n not in names]
    return names


def _depends_on(hashes: list[str], coords: list[tuple[int, ...]], axis: int, size: int) -> bool:
    """Does changing `axis` alone (it has `size` values) change the hash somewhere on the grid?"""
    at = dict(zip(coords, hashes))
    return any(at[c[:axis] + (v,) + c[axis + 1:]] != h for c, h in at.items() for v in range(size))


def _seed_note(sweep: Sweep, jobs: list[Job]) -> str:
    if not any(a.path.strip(".") == "seed" for a in sweep.axes):
        return ""
    n = len(sweep.points)
    shared = [j.name for j in jobs if len(j.points) == n]
    if not shared:
        return (f"sweep of seed: every stage inherits the experiment's seed, so every job changes with it "
                f"(no job is shared between the {n} points)")
    return (f"sweep of seed: every stage without a seed of its own inherits the experiment's and changes with it "
            f"(shared: {', '.join(shared)})")


def compile_sweep(sweep: Sweep, suites: Mapping[str, Suite], smoke: bool = False) -> JobGraph:
    """Compile every point of `sweep` and merge the graphs, sharing the jobs that hash alike."""
    if not sweep.points:
        return compile_experiment(sweep.base, suites, smoke=smoke)
    graphs = [compile_experiment(exp, suites, smoke=smoke) for _, exp in sweep.points]
    stages = [j.name for j in graphs[0].jobs]
    for (point, _), g in zip(sweep.points, graphs):
        if [j.name for j in g.jobs] != stages:
            raise HilmaUserError(f"sweep point {point.label}: its stages ({', '.join(j.name for j in g.jobs)}) "
                                 f"are not the others' ({', '.join(stages)}); a sweep may not change the stages")
    sizes = [len(a.values) for a in sweep.axes]
    coords = []
    for i in range(len(sweep.points)):  # itertools.product order: the last axis varies fastest
        c, rest = [], i
        for n in reversed(sizes):
            c.append(rest % n)
            rest //= n
        coords.append(tuple(reversed(c)))
    labels = [p.label for p, _ in sweep.points]
    jobs: list[Job] = []
    name_at: dict[tuple[str, int], str] = {}  # (stage, point index) -> merged job name
    for s, stage in enumerate(stages):
        hashes = [g.jobs[s].hash for g in graphs]
        axes = [a for a in range(len(sweep.axes)) if _depends_on(hashes, coords, a, sizes[a])]
        groups: dict[str, list[int]] = {}
        for i, h in enumerate(hashes):
            groups.setdefault(h, []).append(i)
        for h, members in groups.items():
            first = members[0]
            point = sweep.points[first][0]
            variant = tuple(point.values[a] for a in axes)
            name = f"{stage}[{label_of(variant)}]" if variant else stage
            job = graphs[first].jobs[s]
            for i in members:
                name_at[(stage, i)] = name
            jobs.append(Job(name, job.kind, tuple(name_at[(n, first)] for n in job.needs), job.spec, h, job.env,
                            job.learner, points=tuple(labels[i] for i in members), variant=variant))
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):  # cannot happen for a full grid; say so rather than run the wrong job
        raise HilmaUserError(f"sweep: two jobs named alike ({', '.join(n for n in names if names.count(n) > 1)})")
    base = smoke_experiment(sweep.base) if smoke else sweep.base
    resolved = base.model_dump(mode="json")
    resolved["suites"] = {n: (s.smoke() if smoke else s).model_dump(mode="json") for n, s in suites.items()}
    resolved["sweep"] = {a.path: list(a.values) for a in sweep.axes}
    info = SweepInfo(axes=tuple((a.path, a.label, a.values) for a in sweep.axes), points=tuple(labels),
                     seed_axes=sweep.seed_axes, note=_seed_note(sweep, jobs),
                     point_values=tuple(p.values for p, _ in sweep.points))
    return JobGraph(experiment=sweep.base.name, hash=graph_hash({j.name: j.hash for j in jobs}, smoke),
                    smoke=smoke, jobs=tuple(jobs), resolved=resolved, sweep=info)


def point_names(graph: JobGraph) -> dict[str, list[str]]:
    """Point label -> the names of the jobs it runs (shared ones included), in graph order."""
    assert graph.sweep is not None
    return {p: [j.name for j in graph.jobs if p in j.points] for p in graph.sweep.points}




def compile_spec(path, overrides: list[str] | None = None, sweep_args: list[str] | None = None,
                 smoke: bool = False) -> JobGraph:
    """Load a spec with its `--set` overrides and compile it: its sweep's grid where it has one (a `sweep:`
    section or `--sweep` flags), else the one experiment as `compile_experiment` does."""
    from pathlib import Path

    from hilma.spec.catalog import load_suite
    from hilma.spec.sweep import load_sweep

    sweep = load_sweep(path, overrides or [], sweep_args or [])
    names = sweep_suites(sweep) if sweep.points else referenced_suites(sweep.base)
    suites = {name: load_suite(name, Path(path)) for name in names}
    return compile_sweep(sweep, suites, smoke=smoke)


__all__ = ["compile_spec", "compile_sweep", "format_value", "point_names", "sweep_suites"]
