"""Command line: ``varplan plan SCENE.yaml [--out result.json] [--seed 0]``.

Exit codes: 0 a verified path was found, 1 no path was found, 2 bad input.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from varplan_pin.core.errors import InputError, VarplanError
from varplan_pin.core.files import write_text

# Largest values of the command line's numbers, checked before any work.
MAX_SEED = 2**63 - 1
MAX_RATE_HZ = 100_000.0  # [Hz] trajectory sample rate (joint controllers run at a few kHz)
MAX_WORKERS = 1024
MAX_SEEDS = 1000  # `compare --seeds`

# The library's argument names and the flags that set them: an error of the
# library names the flag the user typed.
FLAGS = {
    "rate_hz": "--rate",
    "time_limit": "--time-limit",
    "seed": "--seed",
    "max_velocity": "--max-velocity",
    "max_acceleration": "--max-acceleration",
    "fmt": "--format",
    "method": "--method",
}


def _integer(low: int, high: int):
    """An argparse type: an integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {value}")
        return value

    return parse


def _positive(high: float, unit: str):
    """An argparse type: a finite number in (0, high]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not 0.0 < value <= high:  # NaN fails too
            raise argparse.ArgumentTypeError(
                f"expected a number > 0 and at most {high:g} {unit}, got {text}"
            )
        return value

    return parse


def _time_limit(text: str) -> float:
    from varplan_pin.core.options import MAX_TIME_LIMIT

    return _positive(MAX_TIME_LIMIT, "s")(text)


_seed = _integer(0, MAX_SEED)
_rate = _positive(MAX_RATE_HZ, "Hz")


def _same_file(a: str | Path, b: str | Path) -> bool:
    """Whether ``a`` and ``b`` name the same file (links followed)."""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def _not_an_input(outputs: dict[str, str | Path | None], inputs: list[str | Path | None]) -> None:
    """Refuse an output (``{flag: path}``) that is one of the ``inputs`` or another output."""
    named = [(flag, path) for flag, path in outputs.items() if path is not None]
    for flag, path in named:
        for source in inputs:
            if source is not None and _same_file(path, source):
                raise InputError(
                    f"{str(path)!r} is an input of this command; writing it would destroy it",
                    field=flag,
                )
    for i, (flag, path) in enumerate(named):
        for other, other_path in named[i + 1 :]:
            if _same_file(path, other_path):
                raise InputError(f"{str(path)!r} is also given to {other}", field=flag)


def _writable_file(path: str | Path | None, option: str, what: str = "") -> Path | None:
    """``path`` as a file that can be written, checked before any work is done.

    Its folder is created; an existing folder at ``path`` or a folder that
    cannot be written is an input error naming ``option`` (and ``what`` the
    file is, for a file derived from the option's value).
    """
    if path is None:
        return None
    out = Path(path)
    if out.is_dir():
        raise InputError(f"{str(out)!r}{what} is a folder; give a file name", field=option)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(
            f"cannot create the folder of {str(out)!r} ({exc.strerror})", field=option
        ) from None
    if not os.access(out.parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise InputError(f"{str(out)!r} is not writable", field=option)
    return out


def _writable_folder(path: str | None, option: str) -> Path | None:
    """``path`` as a folder that can be written (created if missing)."""
    if path is None:
        return None
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{str(out)!r} is a file; give a folder", field=option)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {str(out)!r} ({exc.strerror})", field=option) from None
    if not os.access(out, os.W_OK):
        raise InputError(f"{str(out)!r} is not writable", field=option)
    return out


def _summary(result) -> str:
    m = result.metrics
    lines = [
        f"scene      {result.scene}",
        f"found      {result.found}" + (f"  ({result.reason})" if result.reason else ""),
        f"solver     {result.solver}  seed {result.seed}",
    ]
    if m:
        lines += [
            f"length     {m['path_length']:.4f} rad total joint movement "
            f"(monotonic optimum {m['optimal_length']:.4f} rad, L2 {m['l2_length']:.4f} rad)",
            f"clearance  {_clearance_line(result)}",
            f"ends       start error {m['start_error']:.2e} m, goal error {m['goal_error']:.2e} m",
            f"curvature  max {m['curvature_max']:.3f}, mean {m['curvature_mean']:.3f}",
        ]
    stats = result.solver_stats
    if stats:
        lines.append(
            f"solver     {stats['attempts']} attempt(s), {stats['iterations']} iterations, "
            f"{stats['function_evaluations']} evaluations, status {stats['status']}"
        )
        for label in ("start", "goal"):
            if f"{label}_member" in stats:
                lines.append(f"{label:<10} reached member {stats[f'{label}_member']} of the set")
        for c in stats.get("path_constraints", []):
            state = "holds" if c["holds"] else "violated"
            lines.append(
                f"path       {c['key']} {state}: largest value {c['max']:.4g} "
                f"over {c['checked']} certified configurations"
            )
    lines.append(f"time       {result.timing.get('total_s', float('nan')):.2f} s")
    return "\n".join(lines)


def _clearance_line(result) -> str:
    """The clearance figures of a result, as ``varplan verify`` prints them."""
    from varplan_pin.geometry.verification import clearance_words

    m = result.metrics
    if not result.found:
        return f"{m['min_distance']:.4g} m smallest certified bound (the path is not clear)"
    return clearance_words(m["min_distance"], m.get("min_distance_sampled"))


def _add_view_flags(p: argparse.ArgumentParser, live_help: str) -> None:
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML page (meshcat)")
    p.add_argument("--figures", metavar="DIR", help="write the paper's figures a-d (png, svg)")
    p.add_argument("--viz", action="store_true", help=live_help)


def _views(scene, result, args: argparse.Namespace) -> None:
    if not (args.html or args.figures or args.viz):
        return
    if result.control_points.size == 0:
        print("views      skipped: no path to show", file=sys.stderr)
        return
    from varplan_pin.viz import paper_figures, serve, static_html

    try:
        if args.html:
            print(f"wrote      {static_html(scene, result, args.html)}")
        if args.figures:
            for path in paper_figures(scene, result, args.figures).paths:
                print(f"wrote      {path}")
        if args.viz:
            serve(scene, result, wait=True)
    except ValueError as exc:  # a result planned for another robot
        raise InputError(str(exc)) from None


def _cmd_show(args: argparse.Namespace) -> int:
    from varplan_pin.planning.result import Result

    scene = _scene(args.scene or _scene_of(args.result))
    _not_an_input({"--html": args.html}, [args.result, scene.source])
    _writable_file(args.html, "--html")
    _writable_folder(args.figures, "--figures")
    result = Result.from_json(args.result)
    if result.control_points.size == 0:
        raise InputError(f"no path to show ({result.reason})", source=args.result)
    args.viz = args.viz or not (args.html or args.figures)  # default: live viewer
    _views(scene, result, args)
    return 0


def _cmd_plan(args: argparse.Namespace) -> int:
    from varplan_pin.scene import load_scene, plan

    if (args.scene is None) == (args.mbm is None):
        raise InputError("give either a scene file or --mbm FAMILY:INDEX", field="plan")
    # Every output is checked before planning: a plan is not lost to a bad path.
    out = _writable_file(args.out, "--out")
    timed = None
    if args.timing and args.out:
        timed = out.with_suffix(".trajectory.json")
        _writable_file(timed, "--out", " (the trajectory written beside --out)")
    _writable_file(args.html, "--html")
    _writable_folder(args.figures, "--figures")
    scene_file = args.scene if args.scene and os.path.isfile(args.scene) else None
    _not_an_input({"--out": out, "--html": args.html, "--out (trajectory)": timed}, [scene_file])
    if args.mbm is not None:
        from varplan_pin.bench import mbm

        scene = mbm.problem_scene(mbm.parse_spec(args.mbm), args.goal, solver=args.solver or "al")
    else:
        scene = load_scene(args.scene)
    overrides = {"seed": args.seed, "time_limit": args.time_limit, "solver": args.solver}
    result = plan(scene, **overrides)
    if args.mbm is not None:  # so that verify, export and show find its scene
        result.scene_file = f"{MBM_PREFIX}{args.mbm}:{args.goal}"
    print(_summary(result))
    traj = None
    if args.timing and result.found:
        traj = result.trajectory(scene.robot, method=args.timing)
        traj.sample_times(args.rate)  # the sample count is checked before anything is written
        print(f"timing     {args.timing}: duration {traj.duration:.3f} s")
    if out is not None:
        result.to_json(out)
        print(f"wrote      {out}")
    if traj is not None and timed is not None:
        from varplan_pin.trajectory.export import export

        export(traj, timed, "json", rate_hz=args.rate)
        print(f"wrote      {timed} ({args.rate:g} Hz)")
    _views(scene, result, args)
    return 0 if result.found else 1


def _cmd_bench(args: argparse.Namespace) -> int:
    from varplan_pin.bench import mbm
    from varplan_pin.bench import records as bench
    from varplan_pin.bench.batch import dask_executor, plan_many

    families = args.families.split(",") if args.families else None
    problems = list(mbm.iter_problems(families, args.per_family))
    peers = [peer for peer in (args.peers or "").split(",") if peer]
    from varplan_pin.solvers import get_backend

    solvers = [name.strip() for name in args.solver.split(",") if name.strip()]
    for name in solvers:
        get_backend(name)  # SolverNotFound (exit 2) before any problem runs
    goals = ["pose", "config"] if args.goal == "both" else args.goal.split(",")
    for goal in goals:
        if goal not in mbm.GOAL_MODES:
            raise InputError(
                f"unknown goal mode {goal!r}; expected both or a comma-separated list of "
                f"{', '.join(mbm.GOAL_MODES)}",
                field="--goal",
            )
    out = _writable_file(args.out, "--out")
    _writable_file(args.summary, "--summary")
    paths = _writable_file(args.paths, "--paths") if args.paths else None
    _not_an_input({"--out": out, "--summary": args.summary, "--paths": paths}, [])
    write_text(out, "", "the records")
    if paths:
        write_text(paths, "", "the paths")
    session = dask_executor(args.dask, workers=args.workers) if args.dask else None
    records: list[dict] = []

    def without_paths(batch):
        """The records without their paths; the paths go to ``--paths`` as they come."""
        for record in batch:
            record, line = bench.split_path(record)
            if line is not None:
                bench.write_records(paths, [line])
            yield record

    def run(goal: str, method: str, limit: float) -> list[dict]:
        batch = plan_many(
            problems,
            session.executor if session else None,
            workers=args.workers,
            goal=goal,
            method=method,
            seed=args.seed,
            time_limit=limit,
            **({"keep_path": True} if paths else {}),
        )
        batch = without_paths(batch) if paths else batch
        return bench.write_records(out, _progress(batch, len(problems), f"{method} {goal}"))

    try:
        for goal in goals:
            for solver in solvers:
                records += run(goal, solver, args.time_limit or bench.DEFAULT_TIME_LIMIT)
        for peer in peers:
            # Peers plan to the goal configuration whatever the goal mode:
            # one run, listed under every mode for the comparison.
            runs = run(goals[0], peer, args.peer_time_limit)
            records += runs
            for goal in goals[1:]:
                records += [{**r, "goal": goal} for r in runs]
    finally:
        if session:
            session.close()
    table = bench.format_summary(bench.summarize(records))
    print(table)
    print(f"wrote      {out}")
    if paths:
        print(f"wrote      {paths}")
    if args.summary:
        from varplan_pin.bench.provenance import header

        write_text(args.summary, header(workers=args.workers) + "\n" + table + "\n", "the summary")
        print(f"wrote      {args.summary}")
    return 0


def _progress(records, total: int, label: str):
    """A tqdm bar on a terminal, the plain iterator otherwise."""
    if not sys.stderr.isatty():
        return records
    from tqdm import tqdm

    return tqdm(records, total=total, desc=label, unit="problem", file=sys.stderr)


def _cmd_table(args: argparse.Namespace) -> int:
    from varplan_pin.planning.result import Result

    results = [Result.from_json(name) for name in args.results]
    print(
        "| scene | found | path length [rad] | monotonic optimum [rad] | L2 length [rad] "
        "| min distance [m] | max end error [m] | attempts | time [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        m = r.metrics
        total = _cell(r.timing, "total_s", ".1f")
        if not m:
            print(f"| {r.scene} | no | | | | | | | {total} |")
            continue
        errors = [m[k] for k in ("start_error", "goal_error") if k in m]
        print(
            f"| {r.scene} | {'yes' if r.found else 'no'} | {_cell(m, 'path_length', '.3f')} "
            f"| {_cell(m, 'optimal_length', '.3f')} | {_cell(m, 'l2_length', '.3f')} "
            f"| {_cell(m, 'min_distance', '.4f')} "
            f"| {format(max(errors), '.1e') if errors else ''} "
            f"| {r.solver_stats.get('attempts', '')} | {total} |"
        )
    return 0


def _cell(values, key: str, spec: str) -> str:
    """``values[key]`` formatted with ``spec``; empty if it is missing."""
    value = values.get(key)
    return "" if value is None else format(value, spec)


def _cmd_compare(args: argparse.Namespace) -> int:
    if args.same_start:
        return _cmd_compare_solvers(args)
    from varplan_pin.bench import compare

    methods = args.methods.split(",") if args.methods else None
    unknown = set(methods or []) - set(compare.METHODS)
    if unknown:
        raise InputError(f"unknown method(s) {sorted(unknown)}; available: {list(compare.METHODS)}")
    _writable_folder(args.out, "--out")
    from tqdm import tqdm

    total = len(args.scenes) * args.seeds * len(methods or compare.METHODS)
    # A bar on a terminal, silence otherwise (logs, CI).
    bar = tqdm(total=total, unit="plan", disable=not sys.stderr.isatty(), file=sys.stderr)

    def progress(row) -> None:
        bar.set_postfix_str(f"{row.scene} {row.method} seed {row.seed}")
        bar.update()
        if bar.disable:  # no terminal (a log, CI): a line per run instead of the bar
            print(
                f"{row.scene} {row.method} seed {row.seed}: found {row.found}, "
                f"{row.time_s:.2f} s, {row.evaluations} evaluations",
                file=sys.stderr,
                flush=True,
            )

    kept: dict = {}
    rows = compare.run(args.scenes, seeds=args.seeds, methods=methods, progress=progress, keep=kept)
    bar.close()
    overviews = []
    if not args.no_figures:
        from varplan_pin.viz import comparison_figures

        for (name, method, seed), (scene, r_i) in kept.items():
            pair = kept.get((name, "II", seed))
            if method == "I-al" and seed == 0 and pair and r_i.found and pair[1].found:
                figures = comparison_figures(scene, r_i, pair[1], Path(args.out) / "figures")
                print(f"wrote {len(figures.paths)} comparison figures for {name}")
                overviews += [p for p in figures.paths if p.name.endswith("_all.png")]
    js, md = compare.write(rows, args.out, overviews)
    print(compare.markdown(rows))
    print(f"\nwrote {js} and {md}")
    return 0


MBM_PREFIX = "mbm:"


def _scene(spec):
    """The scene named by ``spec``: a file, ``paper:NAME``, ``scene:NAME``, or
    ``mbm:FAMILY:INDEX:GOAL`` (a MotionBenchMaker problem, as ``plan --mbm``
    records it in its results)."""
    from varplan_pin.scene import load_scene

    if isinstance(spec, str) and spec.startswith(MBM_PREFIX):
        from varplan_pin.bench import mbm

        family_index, _, goal = spec[len(MBM_PREFIX) :].rpartition(":")
        if goal not in mbm.GOAL_MODES or not family_index:
            raise InputError(
                f"expected mbm:FAMILY:INDEX:GOAL with GOAL one of {list(mbm.GOAL_MODES)}, "
                f"got {spec!r}",
                field="scene",
            )
        return mbm.problem_scene(mbm.parse_spec(family_index), goal)
    return load_scene(spec)


def _scene_of(result_path: str) -> str:
    """The scene file a saved result was planned for."""
    from varplan_pin.planning.result import Result

    source = Result.from_json(result_path).scene_file
    if not source:
        raise InputError("the result names no scene file; pass --scene", source=result_path)
    if not source.startswith((MBM_PREFIX, "paper:")) and not os.path.isfile(source):
        state = "is a folder" if os.path.isdir(source) else "does not exist"
        raise InputError(
            f"the scene file {source!r} {state}; pass --scene", result_path, "scene_file"
        )
    return source


def _cmd_compare_solvers(args: argparse.Namespace) -> int:
    from varplan_pin.bench import same_start

    _writable_folder(args.out, "--out")
    backends = args.solvers.split(",") if args.solvers else None

    def progress(row) -> None:
        print(
            f"{row.scene} {row.backend} seed {row.seed}: found {row.found}, {row.status}, "
            f"{row.iterations} iterations, {row.time_s:.2f} s"
            + (f" ({row.reason})" if row.reason else ""),
            file=sys.stderr,
            flush=True,
        )

    rows = same_start.run(
        args.scenes,
        seeds=args.seeds,
        backends=backends,
        time_limit=args.time_limit,
        progress=progress,
    )
    js, md = same_start.write(rows, args.out)
    print(same_start.markdown(rows))
    print(f"wrote {js} and {md}")
    return 0


def _cmd_time(args: argparse.Namespace) -> int:
    from varplan_pin.scene.saved_results import parse_limits_option, retime_saved_result

    scene = _scene(args.scene or _scene_of(args.result))
    _not_an_input({"--out": args.out, "--plot": args.plot}, [args.result, scene.source])
    _writable_file(args.out, "--out")
    _writable_file(args.plot, "--plot")
    code, summary = retime_saved_result(
        args.result,
        scene,
        args.out,
        args.format,
        method=args.method,
        rate_hz=args.rate,
        max_velocity=parse_limits_option(args.max_velocity, "--max-velocity"),
        max_acceleration=parse_limits_option(args.max_acceleration, "--max-acceleration"),
        verify=not args.no_verify,
        plot=args.plot,
        tolerances=_tolerances(args),
    )
    print(summary)
    return code


def _tolerances(args: argparse.Namespace):
    """The verifier's tolerances: its defaults, or the flags given (never the result's)."""
    from varplan_pin.scene.saved_results import VerifierTolerances

    given = {
        name: getattr(args, name)
        for name in ("check_step", "end_tolerance", "safety_margin")
        if getattr(args, name) is not None
    }
    return VerifierTolerances(**given)


def _cmd_verify(args: argparse.Namespace) -> int:
    from varplan_pin.scene.saved_results import load_result_for_scene, reverify

    tolerances = _tolerances(args)
    result, scene = load_result_for_scene(args.result, _scene(args.scene or _scene_of(args.result)))
    ok, reason = reverify(result, scene, tolerances=tolerances)
    print(f"{'ok' if ok else 'FAILED'}: {reason}")
    return 0 if ok else 1


def _add_tolerance_flags(p: argparse.ArgumentParser) -> None:
    """The verifier's tolerances (defaults: the planner's; never read from the result)."""
    p.add_argument(
        "--check-step",
        type=float,
        default=None,
        help="largest joint step between the first checked configurations [rad] (default 0.05)",
    )
    p.add_argument(
        "--end-tolerance",
        type=float,
        default=None,
        help="largest end error accepted [m] (default 0.001)",
    )
    p.add_argument(
        "--safety-margin",
        type=float,
        default=None,
        help="gap every pair must keep over the whole path [m] (default 0: above 1e-5 m)",
    )


def _cmd_robots(args: argparse.Namespace) -> int:
    from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS

    for name, entry in sorted(EXAMPLE_ROBOTS.items()):
        print(f"{name:8s} {entry.urdf}  tool={entry.tool_frame}")
    return 0


def _cmd_scenes(args: argparse.Namespace) -> int:
    import yaml

    from varplan_pin.scene import packaged_scenes
    from varplan_pin.scene.yaml_format import PAPER_PREFIX, SCENE_PREFIX

    headings = {
        PAPER_PREFIX: "The paper's scenes (Shukla et al. 2013, Sec. 6), as paper:NAME:",
        SCENE_PREFIX: "Other packaged scenes, as scene:NAME:",
    }
    scenes = packaged_scenes()
    for prefix, heading in headings.items():
        group = {name: path for name, path in scenes.items() if name.startswith(prefix)}
        if not group:
            continue
        if prefix != PAPER_PREFIX:
            print()
        print(heading)
        for name, path in group.items():
            data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
            text = " ".join(str(data.get("description", "")).split())
            sentence = re.split(r"\.\s+(?=[A-Z])", text)[0]
            print(f"  {name:30s} {sentence}")
    return 0


def _cmd_solvers(args: argparse.Namespace) -> int:
    from varplan_pin.solvers import BACKENDS, available_backends, unavailable_backends

    for name in available_backends():
        print(f"{name:26s} {BACKENDS[name].description}")
    missing = unavailable_backends()
    if missing:
        print("\nnot usable here:")
        for name, why in sorted(missing.items()):
            print(f"{name:26s} {why}")
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors in one line (as every input error), exit code 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _as_typed(exc: VarplanError) -> str:
    """The message of ``exc``, naming the flag the user typed rather than the
    library's argument it set (``--rate`` for ``rate_hz``)."""
    text = " ".join(str(exc).split())
    field = getattr(exc, "field", None)
    if getattr(exc, "source", None) or not field:
        return text
    name, bracket, index = field.partition("[")
    flag = FLAGS.get(name)
    if flag is None or not text.startswith(f"{field}: "):
        return text
    return f"{flag}{bracket}{index}: {text[len(field) + 2 :]}"


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="varplan", description="Direct variational path planner (Shukla et al. 2013)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan a path for a scene file and print a summary")
    p.add_argument(
        "scene",
        nargs="?",
        default=None,
        help="scene YAML file, paper:NAME or scene:NAME (see `varplan scenes`)",
    )
    p.add_argument("--mbm", metavar="FAMILY:INDEX", help="a MotionBenchMaker problem instead")
    p.add_argument("--goal", choices=["pose", "config"], default="pose", help="MBM goal mode")
    p.add_argument("--out", help="write the result as JSON to this file")
    p.add_argument("--seed", type=_seed, default=None, help="seed (default: the scene's, else 0)")
    p.add_argument("--time-limit", type=_time_limit, default=None, help="wall-clock budget [s]")
    p.add_argument("--solver", default=None, help="backend name (see `varplan solvers`)")
    p.add_argument("--timing", choices=["scale", "toppra"], default=None, help="time the path")
    p.add_argument("--rate", type=_rate, default=100.0, help="trajectory sample rate [Hz]")
    _add_view_flags(p, "show the path in a live meshcat viewer on localhost (Ctrl-C to quit)")
    p.set_defaults(func=_cmd_plan)
    v = sub.add_parser("show", help="view a result JSON: HTML page, figures or live meshcat")
    v.add_argument("result", help="result JSON written by `plan --out`")
    v.add_argument(
        "--scene", default=None, help="the scene (default: the one the result was planned in)"
    )
    _add_view_flags(v, "live meshcat viewer (the default without --html/--figures)")
    v.set_defaults(func=_cmd_show)
    b = sub.add_parser("bench", help="run a benchmark suite: JSON lines and a summary table")
    b.add_argument("suite", choices=["mbm"], help="mbm: MotionBenchMaker Panda (699 problems)")
    b.add_argument("--families", default=None, help="comma-separated families (default all)")
    b.add_argument(
        "--per-family", type=_integer(1, 10**6), default=None, help="first N problems per family"
    )
    b.add_argument(
        "--solver",
        default="al",
        help="our backends, comma-separated (e.g. al,ipopt,casadi:bonmin; see `varplan solvers`)",
    )
    b.add_argument(
        "--goal",
        default="pose",
        help="goal modes: both (pose and config) or a comma-separated list of "
        "pose, config, pose_set, pose_free_z",
    )
    b.add_argument("--peers", default=None, help="comma-separated peers to run too, e.g. ompl")
    b.add_argument(
        "--workers",
        type=_integer(1, MAX_WORKERS),
        default=None,
        help="processes (default: all cores)",
    )
    b.add_argument("--dask", default=None, metavar="ADDRESS", help="local or tcp://HOST:PORT")
    b.add_argument("--seed", type=_seed, default=0)
    b.add_argument(
        "--time-limit",
        type=_time_limit,
        default=None,
        help="our wall-clock safety net per problem [s] (default: the library's)",
    )
    b.add_argument("--peer-time-limit", type=_time_limit, default=5.0, help="peer budget [s]")
    b.add_argument("--out", default="out/bench_mbm.jsonl", help="JSON lines output")
    b.add_argument("--summary", default=None, help="also write the summary table here")
    b.add_argument(
        "--paths",
        default=None,
        metavar="FILE",
        help="also write every path (B-spline control points, peers' waypoints) as JSON lines",
    )
    b.set_defaults(func=_cmd_bench)

    t = sub.add_parser("table", help="print result JSON files as a Markdown table")
    t.add_argument("results", nargs="+", help="result JSON files written by `plan --out`")
    t.set_defaults(func=_cmd_table)
    c = sub.add_parser("compare", help="Method I (al, ipopt) against Method II over seeds")
    c.add_argument(
        "scenes",
        nargs="+",
        help="scene YAML files, paper:NAME or scene:NAME (see `varplan scenes`)",
    )
    c.add_argument(
        "--seeds",
        type=_integer(1, MAX_SEEDS),
        default=5,
        help="seeds 0..N-1 per scene (default 5)",
    )
    c.add_argument("--methods", default=None, help="comma-separated subset of I-al,I-ipopt,II")
    c.add_argument("--out", default="out/compare", help="folder for compare.json / compare.md")
    c.add_argument("--no-figures", action="store_true", help="skip the Method I vs II figures")
    c.add_argument(
        "--same-start",
        action="store_true",
        help="compare NLP solvers: every backend, one solve from the same guess, no restarts",
    )
    c.add_argument(
        "--solvers",
        default=None,
        help="with --same-start: comma-separated backends (default al,ipopt,casadi:bonmin)",
    )
    c.add_argument(
        "--time-limit",
        type=_time_limit,
        default=60.0,
        help="with --same-start: wall-clock safety net of each solve [s] (default 60)",
    )
    c.set_defaults(func=_cmd_compare)
    tm = sub.add_parser(
        "export", help="re-verify a saved result, time it within joint limits and export it"
    )
    tm.add_argument("result", help="result JSON written by `plan --out`")
    tm.add_argument("--scene", default=None, help="scene YAML (default: the one it was planned in)")
    tm.add_argument("--out", required=True, help="output file (.csv, .json, or any with --format)")
    tm.add_argument(
        "--format",
        choices=["csv", "json", "ros"],
        default=None,
        help="csv | json | ros (ROS 2 JointTrajectory as JSON); default: from --out",
    )
    tm.add_argument(
        "--method",
        choices=["scale", "toppra"],
        default="scale",
        help="scale (quintic, no dependency; default) or toppra (time-optimal, "
        "pip install 'varplan_pin[timing]')",
    )
    tm.add_argument("--rate", type=_rate, default=100.0, help="sample rate [Hz] (default 100)")
    tm.add_argument(
        "--max-velocity",
        default=None,
        help="rad/s, one number or one per joint 'v1,v2,...' (default: the URDF's)",
    )
    tm.add_argument(
        "--max-acceleration",
        default=None,
        help="rad/s^2, same form (default: 2 x the velocity limits)",
    )
    tm.add_argument("--no-verify", action="store_true", help="skip the re-verification")
    _add_tolerance_flags(tm)
    tm.add_argument("--plot", default=None, help="also write a PNG of positions and velocities")
    tm.set_defaults(func=_cmd_time)
    vf = sub.add_parser("verify", help="re-verify a saved result in a scene (exit 0 ok, 1 not)")
    vf.add_argument("result", help="result JSON written by `plan --out`")
    vf.add_argument("--scene", default=None, help="scene YAML (default: the one it was planned in)")
    _add_tolerance_flags(vf)
    vf.set_defaults(func=_cmd_verify)
    r = sub.add_parser("robots", help="list the example-robot-data robots known by name")
    r.set_defaults(func=_cmd_robots)
    sc = sub.add_parser(
        "scenes", help="list the packaged scenes (plan them as paper:NAME or scene:NAME)"
    )
    sc.set_defaults(func=_cmd_scenes)
    s = sub.add_parser("solvers", help="list the available solver backends")
    s.set_defaults(func=_cmd_solvers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except VarplanError as exc:
        # Bad input: one clear line, no traceback.
        print(f"varplan: error: {_as_typed(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader went away (`varplan solvers | head`): nothing left to say.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a file the commands read or write, outside the checked paths
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"varplan: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
