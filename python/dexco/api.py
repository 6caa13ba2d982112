"""The public API of the dexco package (re-exported by ``dexco``)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ._core import _dexco

#: A table: a pandas DataFrame when pandas is installed, else a list of dicts (one per row).
Table = Any


def _table(rows: list[dict], columns: Sequence[str] | None = None) -> Table:
    try:
        import pandas
    except ImportError:
        return rows
    return pandas.DataFrame.from_records(rows, columns=columns)


def _text(value: Any) -> str:
    """A value as the command line would be given it (floats exactly: repr round-trips)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _path(p: str | os.PathLike | None) -> str | None:
    return None if p is None else os.fspath(p)


def params(
    preset: str = "default",
    *,
    hand: str | os.PathLike | None = None,
    hand_map: str | os.PathLike | None = None,
) -> Table:
    """The design space: each parameter's ``name``, range ``lo`` – ``hi``, ``unit``, the ``baseline`` value of
    the preset's hand (``default``: dexco's baseline; ``paper``: the Menagerie reference hand) and what it
    changes (``applied_to``), then the morphology families (the hand's shape, ``baseline`` their neutral value).
    The same tables as ``dexco params``. With ``hand`` (an MJCF file, its mapping
    beside it as FILE.toml or ``hand_map``), ``not_applicable`` says why a parameter cannot apply to that hand
    (``None`` where it can)."""
    rows = [
        {"name": n, "lo": lo, "hi": hi, "unit": u, "baseline": b, "applied_to": a, "not_applicable": w}
        for (n, lo, hi, u, a, b, w) in _dexco.params(preset, _path(hand), _path(hand_map))
    ]
    return _table(rows, ["name", "lo", "hi", "unit", "baseline", "applied_to", "not_applicable"])


class Design:
    """A hand design: every parameter of the design space has a value.

    ``Design(file=None, values=None, preset="default", **params)`` reads like ``dexco evaluate --design FILE
    --param NAME=VALUE``: the TOML or JSON design file (if any) over the preset's hand, then ``values`` (a
    mapping, for dotted names such as ``"range_expand.thj2"``), then the keyword arguments. Every value is
    checked as the CLI checks it; bad input raises ``ValueError`` with the CLI's message. ``hand`` (an MJCF hand
    file, its mapping beside it or ``hand_map``) makes a design of that hand's joints and fingers
    (``range_expand.<joint>``, ``tip_length_scale.<finger>``); by default the built-in Allegro hand's.
    """

    __slots__ = ("_core", "preset")

    def __init__(
        self,
        file: str | os.PathLike | None = None,
        values: Mapping[str, Any] | None = None,
        *,
        preset: str = "default",
        hand: str | os.PathLike | None = None,
        hand_map: str | os.PathLike | None = None,
        **params: Any,
    ):
        assignments = [f"{k}={_text(v)}" for k, v in {**(values or {}), **params}.items()]
        self._core = _dexco.load(
            None if file is None else os.fspath(file), assignments, preset, _path(hand), _path(hand_map)
        )
        self.preset = preset

    @classmethod
    def from_file(cls, file: str | os.PathLike, *, preset: str = "default", **params: Any) -> "Design":
        """A design file (TOML, or JSON by extension) over the preset's hand, then ``params``."""
        return cls(file, preset=preset, **params)

    def values(self) -> dict[str, float]:
        """Every parameter, name → value (the fingertip lengths per finger)."""
        return dict(self._core.values())

    def changes(self) -> dict[str, float]:
        """The parameters that differ from dexco's baseline hand."""
        return dict(self._core.changes())

    def to_toml(self) -> str:
        """The design as a design file that ``dexco`` and :class:`Design` read back."""
        return self._core.to_toml()

    def __getitem__(self, name: str) -> float:
        return self._core.get(name)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Design) and self._core == other._core

    def __repr__(self) -> str:
        return f"Design({self._core.label()})"


def _design(
    design: Design | Mapping[str, Any] | str | os.PathLike | None,
    preset: str | None,
    hand: str | os.PathLike | None = None,
    hand_map: str | os.PathLike | None = None,
) -> Design:
    if isinstance(design, Design):
        return design
    on = {"preset": preset or "default", "hand": hand, "hand_map": hand_map}
    if design is None:
        return Design(**on)
    if isinstance(design, Mapping):
        return Design(values=design, **on)
    return Design(design, **on)


def objects(name: str) -> list[str]:
    """The objects a name stands for: the members of a set (``set10``, ``heldout10``, ``replica10``), else the object itself
    (``cube``, ``set10:3``, ``cylinder:radius=0.028,friction=0.4``), checked as the CLI checks ``--object``."""
    return list(_dexco.objects(name))


def _objects(object: str | Iterable[str]) -> list[str]:
    names = [object] if isinstance(object, str) else list(object)
    return [o for name in names for o in objects(name)]


def scene_xml(
    design: Design | Mapping[str, Any] | None = None,
    object: str = "cube",
    *,
    hand: str | os.PathLike | None = None,
    hand_map: str | os.PathLike | None = None,
) -> str:
    """The MJCF of the scene, hand and object, with the settled initial state as keyframe ``home``: what
    ``dexco scene`` writes, loadable by ``mujoco.MjModel.from_xml_string``. ``hand`` is an MJCF hand file (its
    mapping beside it as FILE.toml, or ``hand_map``), as ``--hand``; by default the built-in Allegro hand."""
    return _dexco.scene_xml(_design(design, None, hand, hand_map)._core, object, _path(hand), _path(hand_map))


@dataclass(eq=False)
class Trajectory:
    """One episode's world at every control step, in the scene :attr:`xml`.

    Rows of ``time``, ``qpos``, ``qvel`` and ``state`` are the world before the first control step and after
    each one (``steps + 1`` rows); row ``t`` of ``ctrl`` is the control held over step ``t`` (``steps`` rows),
    for ``substeps`` physics steps. ``state`` is MuJoCo's full integration state (``mj_getState`` with
    ``mjSTATE_INTEGRATION``), so ``mj_setState`` puts a simulation at any row exactly.
    """

    object: str
    seed: int
    xml: str
    substeps: int
    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    state: np.ndarray

    def replay(self, steps: int | None = None):
        """Replays the controls in Python MuJoCo (needs the ``mujoco`` package) from keyframe ``home``: returns
        ``(model, data)`` after ``steps`` control steps (all by default)."""
        import mujoco

        model = mujoco.MjModel.from_xml_string(self.xml)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        mujoco.mj_forward(model, data)
        for u in self.ctrl[: len(self.ctrl) if steps is None else steps]:
            data.ctrl[:] = u
            mujoco.mj_step(model, data, nstep=self.substeps)
        return model, data


def _trajectory(object: str, seed: int, xml: str, raw: dict) -> Trajectory:
    rows = raw["rows"]

    def array(key: str, width: int, n: int) -> np.ndarray:
        return np.frombuffer(raw[key], dtype=np.float64).reshape(n, width)

    return Trajectory(
        object=object,
        seed=seed,
        xml=xml,
        substeps=raw["substeps"],
        time=np.frombuffer(raw["time"], dtype=np.float64),
        qpos=array("qpos", raw["nq"], rows),
        qvel=array("qvel", raw["nv"], rows),
        ctrl=array("ctrl", raw["nu"], rows - 1),
        state=array("state", raw["nstate"], rows),
    )


@dataclass
class Evaluation:
    """What :func:`evaluate` returns.

    ``report`` is the JSON document ``dexco evaluate --out`` writes (as a dict); ``episodes`` its per-episode
    metrics as a table; ``summary`` the means and standard deviations; ``trajectories`` one
    :class:`Trajectory` per episode (in the episodes' order) when recorded; ``scenes`` each object's MJCF.
    """

    report: dict
    scenes: dict[str, str]
    trajectories: list[Trajectory] = field(default_factory=list)

    @property
    def summary(self) -> dict:
        return self.report["summary"]

    @property
    def episodes(self) -> Table:
        rows = []
        for e in self.report["episodes"]:
            row = {k: v for k, v in e.items() if k != "terms"}
            row.update({f"terms.{k}": v for k, v in (e.get("terms") or {}).items()})
            rows.append(row)
        return _table(rows)


def _progress_callback(progress: bool | Callable[[int, int], Any] | None, total: int):
    """A ``(done, total)`` callback: tqdm's bar (the notebook one in a notebook) for ``True``, if tqdm is
    installed."""
    if callable(progress):
        return progress, None
    if not progress:
        return None, None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=total, unit="step", desc="dexco evaluate")

    def update(done: int, _total: int) -> None:
        bar.update(done - bar.n)

    return update, bar


def evaluate(
    design: Design | Mapping[str, Any] | str | os.PathLike | None = None,
    object: str | Iterable[str] = "cube",
    seeds: int | Iterable[int] = 1,
    steps: int | None = None,
    controller: str = "mppi",
    settings: Mapping[str, Any] | None = None,
    *,
    preset: str | None = None,
    workers: int | None = None,
    record: bool = True,
    progress: bool | Callable[[int, int], Any] | None = True,
    hand: str | os.PathLike | None = None,
    hand_map: str | os.PathLike | None = None,
) -> Evaluation:
    """Closed-loop episodes of ``controller`` (``mppi`` or ``dial``) on ``design``, as ``dexco evaluate`` runs
    them: for each object (a name, a set such as ``set10``, or a list), one episode per seed (``seeds``: a count
    ``n`` for seeds ``0 … n−1``, as ``--episodes n``, or the seeds themselves). ``steps`` is
    ``episode.steps``; ``settings`` are the ``--set`` keys (``{"mppi.samples": 40}``); ``preset`` the evaluator
    (by default the design's).

    Episodes run in parallel on ``workers`` threads (default: one per core, at most one per episode) with the
    GIL released, each with ``threads`` rollout threads (default: the cores shared out among the workers; the
    results do not depend on either). ``progress`` shows a tqdm bar (``True``) or calls ``progress(done,
    total)`` with control steps. Ctrl-C stops every episode at its next control step and raises
    ``KeyboardInterrupt`` once their threads have ended. ``hand`` is an MJCF hand file (its mapping beside it
    as FILE.toml, or ``hand_map``), as ``--hand``; by default the built-in Allegro hand. One process can
    evaluate several hands, one call each.
    """
    # Checked in the CLI's order: the design, the settings, the objects.
    d = _design(design, preset, hand, hand_map)
    preset = preset or d.preset
    values = dict(settings or {})
    if steps is not None:
        values["episode.steps"] = steps
    assignments = [f"{k}={_text(v)}" for k, v in values.items()]
    episode_steps = int(json.loads(_dexco.settings(preset, assignments))["episode"]["steps"])
    names = _objects(object)
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    episodes = len(names) * len(seed_list)
    cores = _cores()
    workers = max(1, min(workers or cores, max(episodes, 1)))
    if "threads" not in values:
        assignments.append(f"threads={max(1, cores // workers)}")
    total_steps = episodes * episode_steps
    callback, bar = _progress_callback(progress, total_steps)
    try:
        report, xml, raws = _dexco.evaluate(
            d._core,
            names,
            seed_list,
            controller,
            assignments,
            preset,
            workers,
            record,
            callback,
            _path(hand),
            _path(hand_map),
        )
    finally:
        if bar is not None:
            bar.close()
    scenes = dict(zip(names, xml))
    pairs = [(o, s) for o in names for s in seed_list]
    trajectories = [
        _trajectory(o, s, scenes[o], raw) for (o, s), raw in zip(pairs, raws) if raw is not None
    ]
    return Evaluation(report=json.loads(report), scenes=scenes, trajectories=trajectories)


_EVALUATION_COLUMNS = [
    "id", "search", "step", "stage", "status", "objective", "score", "score_se", "return_mean", "return_se",
    "rotation_mean", "rotation_se", "wall_s", "attempts", "worker", "finished_at", "error",
]


@dataclass
class Run:
    """A codesign run read from its store (``runs.sqlite`` in the run directory, or a PostgreSQL study).

    ``evaluations``: one row per stored evaluation (the design's parameters as ``design.NAME`` columns,
    ``objects``, ``seeds``, ``controller``); ``pairs``: one row per evaluated (object, seed) pair of each
    evaluation; ``config`` the resolved config (``config_toml`` as stored); ``stage1`` each parameter's
    verdict; ``stage3`` the paired tests of the held-out comparison (best and the paper's hand − baseline per
    controller and metric, with the 95 % interval); ``chosen`` the chosen design's every parameter, name →
    value, as ``best_design.toml``, ``dexco report`` and ``dexco compare`` hold it (``None`` for a run stopped
    before the race chose one); ``finished`` whether the pipeline ran to its end.
    """

    config: dict
    config_toml: str
    raw_evaluations: list[dict]
    raw_stage1: list[dict]
    raw_stage3: list[dict]
    chosen: dict[str, float] | None
    finished: bool

    @property
    def evaluations(self) -> Table:
        rows = []
        for e in self.raw_evaluations:
            row = {k: e.get(k) for k in _EVALUATION_COLUMNS}
            row["objects"] = e.get("objects")
            row["seeds"] = e.get("seeds")
            row["controller"] = (e.get("controller") or {}).get("name")
            row.update({f"design.{k}": v for k, v in (e.get("design") or {}).items()})
            rows.append(row)
        return _table(rows)

    @property
    def pairs(self) -> Table:
        rows = []
        for e in self.raw_evaluations:
            for p in e.get("pair_values") or []:
                rows.append(
                    {
                        "id": e["id"],
                        "search": e["search"],
                        "step": e["step"],
                        "stage": e["stage"],
                        "object": p.get("object"),
                        "seed": p.get("seed"),
                        "return": p.get("return"),
                        "rotation": p.get("rotation"),
                        "status": p.get("status"),
                    }
                )
        return _table(
            rows, ["id", "search", "step", "stage", "object", "seed", "return", "rotation", "status"]
        )

    @property
    def stage1(self) -> Table:
        rows = []
        for r in self.raw_stage1:
            c = r.get("confirmed") or {}
            rows.append(
                {
                    "param": r["param"],
                    "active": r["active"],
                    "best_value": r.get("best_value"),
                    "improvement": r.get("improvement"),
                    "diff_mean": c.get("mean"),
                    "ci_lo": c.get("ci_lo"),
                    "ci_hi": c.get("ci_hi"),
                    "p": c.get("p"),
                    "n": c.get("n"),
                }
            )
        return _table(rows, ["param", "active", "best_value", "improvement", "diff_mean", "ci_lo", "ci_hi", "p", "n"])

    @property
    def stage3(self) -> Table:
        rows = [
            {
                "controller": t["controller"],
                "comparison": t["comparison"],
                "metric": t["metric"],
                "n": t["diff"]["n"],
                "mean": t["diff"]["mean"],
                "ci_lo": t["diff"]["ci_lo"],
                "ci_hi": t["diff"]["ci_hi"],
                "p": t["diff"]["p"],
                "wins": t["diff"]["wins"],
                "verdict": t["diff"]["verdict"],
            }
            for t in self.raw_stage3
        ]
        return _table(
            rows, ["controller", "comparison", "metric", "n", "mean", "ci_lo", "ci_hi", "p", "wins", "verdict"]
        )


def open_run(dir: str | os.PathLike, store: str | None = None, study: str | None = None) -> Run:
    """Reads a codesign run: ``runs.sqlite`` in ``dir``, or the PostgreSQL ``store``
    (``postgresql://user@host:port/db``) under ``study`` (default: the directory's name), as ``dexco report``
    does."""
    doc = json.loads(_dexco.read_run(os.fspath(dir), store, study))
    return Run(
        config=doc["config"],
        config_toml=doc["config_toml"],
        raw_evaluations=doc["evaluations"],
        raw_stage1=doc["stage1"],
        raw_stage3=doc["stage3"],
        chosen=doc["chosen"],
        finished=doc["finished"],
    )


def _stage_progress(progress: bool | Callable[..., Any] | None, echo: bool):
    """A ``(stage, done, total, taken_up, best)`` callback and a closer: tqdm's bar per stage (the notebook one in
    a notebook) for ``True`` when tqdm is installed, else the command line's lines when ``echo``."""
    if callable(progress):
        return progress, lambda: None
    if not progress:
        return None, lambda: None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        tqdm = None
    bars: dict[str, Any] = {}

    def close() -> None:
        for bar in bars.values():
            bar.close()
        bars.clear()

    def update(stage: str, done: int, total: int, taken_up: int, best: str) -> None:
        if tqdm is None:
            if echo:
                taken = f" ({taken_up} taken up from the store)" if taken_up else ""
                print(f"{stage}: {done}/{total} done{taken}{', ' + best if best else ''}", flush=True)
            return
        if stage not in bars:
            close()
            bars[stage] = tqdm(total=total, unit="evaluation", desc=stage)
        bar = bars[stage]
        bar.update(done - bar.n)
        if best:
            bar.set_postfix_str(best)

    return update, close


def codesign(
    preset: str = "quick",
    out: str | os.PathLike = "run",
    *,
    config: str | os.PathLike | None = None,
    store: str | None = None,
    study: str | None = None,
    hand: str | os.PathLike | None = None,
    hand_map: str | os.PathLike | None = None,
    start: str | os.PathLike | None = None,
    echo: bool | Callable[[str], Any] = True,
    progress: bool | Callable[[str, int, int, int, str], Any] | None = True,
) -> Run:
    """``dexco codesign``: runs the whole pipeline in the run directory ``out``, or resumes it where it stopped
    (the same call again). ``preset`` is ``quick``, ``study``, ``paper`` or ``morphology``; ``config`` a TOML
    file merged over it; ``hand`` an MJCF hand file (its mapping beside it, or ``hand_map``), as ``--hand``;
    ``start`` a design file of yours that races beside the baseline and the paper's hand, as ``--start``.

    It runs in this process, the GIL released. The run's account (each stage's verdicts, the choice, stage 3's
    comparisons) is printed, or given line by line to ``echo`` when it is callable (``False``: neither).
    ``progress`` shows a tqdm bar per stage (``True``, when tqdm is installed) or is called as
    ``progress(stage, done, total, taken_up, best)``, ``taken_up`` being the evaluations a resumed run found
    done. Ctrl-C stops every evaluation at its next control step, each keeping its progress, and raises
    ``KeyboardInterrupt`` once the run has stopped; the same call again resumes. Bad input (a config, a hand
    file, a design, a store's refusal) raises ``ValueError``, anything else ``RuntimeError``. Returns the run
    read back (:func:`open_run`)."""
    if callable(echo):
        line = echo
    elif echo:
        def line(text: str) -> None:
            print(text, flush=True)
    else:
        line = None
    update, close = _stage_progress(progress, bool(echo))
    try:
        _dexco.codesign(
            preset,
            _path(config),
            os.fspath(out),
            store,
            study,
            _path(hand),
            _path(hand_map),
            _path(start),
            update,
            line,
        )
    finally:
        close()
    return open_run(out, store, study)
