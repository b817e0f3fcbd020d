"""The ``qpkin`` command line: run | validate | schema | solvers | robots | serve | health | batch | reach.

Exit codes (docs/cli.md):

| code | meaning                                                                 |
|------|-------------------------------------------------------------------------|
| 0    | success                                                                 |
| 1    | the run failed (e.g. the simulation went unstable) or a command failed  |
| 2    | invalid configuration or command-line usage                             |
| 130  | interrupted by Ctrl-C (``run`` still writes what was computed)          |
"""

from __future__ import annotations

import json
import math
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from .errors import ConfigError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID = 2
EXIT_INTERRUPTED = 130

app = typer.Typer(
    name="qpkin",
    help="qpkin: kinematic task control for robot arms, one constrained QP per tick.\n\n"
    "Exit codes: 0 ok, 1 run failed, 2 invalid config or usage, 130 interrupted.",
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _console(stderr: bool = False) -> Console:
    c = Console(stderr=stderr)
    if not c.is_terminal:
        c = Console(stderr=stderr, width=120)
    return c


def _fail_config(exc: ConfigError) -> None:
    head = f" {exc.source}:" if exc.source else ""
    lines = [f"invalid configuration{head} {len(exc.problems)} problem(s)"]
    lines += [f"  {p}" for p in exc.problems]
    sys.stderr.write("\n".join(lines) + "\n")


def _resolve_config(config: Path | None) -> Path:
    """A file path, or the name of a packaged configuration (default: panda_circle)."""
    from . import config as cfgmod

    if config is None:
        return cfgmod.packaged(cfgmod.DEFAULT)
    if config.exists() or config.parent != Path("."):
        return config
    stem = config.name[:-5] if config.name.endswith(".yaml") else config.name
    return cfgmod.packaged(stem) if stem in cfgmod.PACKAGED else config


class PlantKind(str, Enum):
    ideal = "ideal"
    mujoco = "mujoco"


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if abs(x) < 100 else f"{x:.0f}"
    return str(x)


def summary_tables(metrics: dict[str, Any]) -> list[Table]:
    """The summary of a run as rich tables (the same numbers as metrics.json)."""
    run = metrics["run"]
    tables: list[Table] = []
    t_tr = run.get("transient_s") or 0.0
    after = f"after {t_tr:.3g} s"
    t = Table(title="Task error (norm over controlled axes)", title_justify="left")
    for col in ("task", "kind", "quantity", "RMS", "max", f"RMS {after}", f"max {after}", "unit"):
        t.add_column(col, justify="left" if col in ("task", "kind", "quantity", "unit") else "right")
    for name, entry in metrics["tasks"].items():
        for key in entry:
            if key.endswith("_rms_mm") or key.endswith("_rms_mrad"):
                quantity, _, unit = key.partition("_rms_")
                t.add_row(
                    name,
                    entry["kind"],
                    quantity,
                    _fmt(entry[key]),
                    _fmt(entry[f"{quantity}_max_{unit}"]),
                    _fmt(entry.get(f"{quantity}_rms_after_transient_{unit}")),
                    _fmt(entry.get(f"{quantity}_max_after_transient_{unit}")),
                    unit,
                )
    tables.append(t)
    j = Table(
        title="Joints: closest approach to a limit, peak velocity and acceleration", title_justify="left"
    )
    for col in (
        "joint",
        "range [rad]",
        "closest [rad]",
        "side",
        "peak |q̇| [rad/s]",
        "bound",
        "%",
        "peak |q̈| [rad/s²]",
        "bound",
        "%",
    ):
        j.add_column(col, justify="left" if col in ("joint", "side", "range [rad]") else "right")
    for name, e in metrics["joints"].items():

        def pct(x: Any, bound: Any) -> str:
            return "—" if x is None or bound is None else f"{100 * x / bound:.0f}"

        j.add_row(
            name,
            f"[{_fmt(e['q_min_rad'])}, {_fmt(e['q_max_rad'])}]",
            _fmt(e["closest_to_limit_rad"]),
            e["closest_side"],
            _fmt(e["peak_abs_qdot_rad_s"]),
            _fmt(e["qdot_bound_rad_s"]),
            pct(e["peak_abs_qdot_rad_s"], e["qdot_bound_rad_s"]),
            _fmt(e["peak_abs_qddot_rad_s2"]),
            _fmt(e["qddot_bound_rad_s2"]),
            pct(e["peak_abs_qddot_rad_s2"], e["qddot_bound_rad_s2"]),
        )
    tables.append(j)
    s = Table(title=f"Solver {run['solver']} and tick status", title_justify="left")
    s.add_column("measure")
    s.add_column("value", justify="right")
    st, tk = metrics["solve_time_us"], metrics["tick_time_us"]
    s.add_row("QP solve p50 / p99 [µs]", f"{_fmt(st['p50'])} / {_fmt(st['p99'])}")
    s.add_row("whole tick p50 / p99 [µs]", f"{_fmt(tk['p50'])} / {_fmt(tk['p99'])}")
    for k, v in metrics["status"].items():
        s.add_row(f"status {k} [ticks]", str(v))
    for name, reasons in metrics.get("stalled", {}).items():
        for why, v in reasons.items():
            s.add_row(f"no progress: {name} {why} [ticks]", str(v))
    s.add_row(
        "ticks / simulated / wall",
        f"{run['ticks']} / {run['simulated_s']:.2f} s / {run['wall_time_s']:.2f} s",
    )
    tables.append(s)
    if "collision" in metrics:
        tables.append(collision_table(metrics["collision"]))
    return tables


def collision_table(c: dict[str, Any]) -> Table:
    """The closest approach of a run with a collision limit (metrics.json "collision")."""
    t = Table(title="Collision: closest approach of any monitored pair", title_justify="left")
    t.add_column("measure")
    t.add_column("value", justify="right")
    d = c["min_distance_m"]
    if d is None:
        t.add_row("closest distance", f"no pair within d_influence ({1e3 * c['d_influence_m']:g} mm)")
    else:
        verdict = "≥ d_safe" if d >= c["d_safe_m"] - 1e-4 else "BELOW d_safe"
        t.add_row("closest distance, mm", f"{1e3 * d:.3f} ({verdict})")
        t.add_row("closest pair, at t (s)", f"{c['closest_pair']}, {c['t_min_s']:.3f}")
    t.add_row("d_safe / d_influence, mm", f"{1e3 * c['d_safe_m']:g} / {1e3 * c['d_influence_m']:g}")
    t.add_row("ticks with a pair within d_influence", str(c["ticks_within_influence"]))
    t.add_row("ticks where a collision row bound", str(c["binding_ticks"]))
    return t


def summary_notes(result: Any) -> list[str]:
    """The lines under the summary tables: the transient, null-space preferences, the docs."""
    from .run.runner import SETTLED_FACTOR, null_space_preferences

    t_tr = result.metrics["run"].get("transient_s") or 0.0
    lines = [
        f"start transient: the first {t_tr:.3g} s, until the top-priority errors stay within "
        f"{SETTLED_FACTOR:g}× their p95 over the second half"
    ]
    for posture, above in null_space_preferences(result.config):
        lines.append(
            f"{posture}: a preference in the null space of {above} — its error is by design, not a failure"
        )
    lines.append("how to read this summary and report.png: docs/cli.md")
    return lines


_RUN_HELP = """Run a configuration in closed loop and write report.png, metrics.json and trajectory.csv.

CONFIG is a YAML file or the name of a packaged configuration (default: panda_circle).

\b
Examples:
  qpkin run                                   # the packaged panda_circle.yaml, 10 s
  qpkin run configs/panda_pose.yaml --duration 2 --out /tmp/pose
  qpkin run panda_circle --plant mujoco       # physics and joint servos instead of an integrator

Exit codes: 0 ok, 1 run failed, 2 invalid config or usage, 130 interrupted (files still written).
"""


def _installed(module: str) -> bool:
    """True when ``module`` can be imported (without importing it)."""
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:  # a finder that refuses it
        return False


@app.command("run", help=_RUN_HELP)
def run_cmd(
    config: Annotated[
        Path | None, typer.Argument(help="YAML file or packaged name.", show_default=False)
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", min=1e-6, help="Length in s (default: run.duration).")
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("qpkin-run"),
    plant: Annotated[PlantKind | None, typer.Option("--plant", help="Override the plant.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    view: Annotated[
        bool, typer.Option("--view", help="Serve a live 3-D view while it runs (needs qpkin[view]).")
    ] = False,
    record: Annotated[
        Path | None, typer.Option("--record", help="Save a recording (.rrd) the viewer plays back.")
    ] = None,
    view_port: Annotated[
        int, typer.Option("--view-port", min=0, max=65535, help="Port of the view's page (0: a free one).")
    ] = 9090,
    view_rate: Annotated[
        float, typer.Option("--view-rate", min=1e-3, help="Frames per simulated second drawn.")
    ] = 30.0,
    pace: Annotated[
        float | None,
        typer.Option(
            "--pace", min=0.0, help="Simulated s per wall s (default: 1 with --view, else 0 = flat out)."
        ),
    ] = None,
) -> None:
    import contextlib
    from contextlib import ExitStack

    from .run.startup import collector_paused, import_mujoco_headless

    startup = ExitStack()  # the collector stays off until the loop starts (qpkin.run.startup)
    startup.enter_context(collector_paused())
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from .run.report import BackgroundReport, write_outputs

    console = _console()
    if not _installed("matplotlib"):  # report.png needs the `report` extra
        console.print("qpkin run writes report.png with matplotlib, which is not installed: "
                      "python -m pip install 'qpkin\\[report]'", highlight=False)
        raise typer.Exit(EXIT_FAILED)
    # forked before the controller stack is imported: matplotlib loads on the other core meanwhile
    report = BackgroundReport().start()
    signals = ExitStack()
    try:
        signals.enter_context(_TerminateAsInterrupt())  # after the fork: the report keeps its own
        import_mujoco_headless()
        from . import config as cfgmod
        from .run.runner import plant_spec, resolved_servo, run, run_start

        def lay_out_report(schema_valid: Any) -> None:
            """Hand the report its layout while the rest of the validation runs."""
            with contextlib.suppress(Exception):  # not buildable: the validation says why next
                report.prepare(run_start(schema_valid, duration, plant.value if plant else None))

        try:
            path = _resolve_config(config)
            cfg = cfgmod.load(path, on_schema_valid=lay_out_report)
        except ConfigError as exc:
            _fail_config(exc)
            raise typer.Exit(EXIT_INVALID) from None
        dur = duration if duration is not None else cfg.run.duration
        pspec = plant_spec(cfg, plant.value if plant else None)
        servo = f" ({resolved_servo(cfg, pspec)} servo)" if pspec.kind == "mujoco" else ""
        console.print(
            f"qpkin run [bold]{cfg.name or path}[/] ({path}) — {dur:g} s, plant "
            f"{pspec.kind}{servo}, solver {cfg.controller.solver}",
            highlight=False,
        )
        publisher = _start_view(cfg, view, record, view_port, view_rate, console)
        startup.close()
        with Progress(
            TextColumn("[progress.description]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("ticks"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=console,
            disable=quiet,
        ) as bar:
            task = bar.add_task("running", total=None)

            def progress(k: int, total: int) -> None:
                bar.update(task, completed=k, total=total)

            try:
                result = run(
                    cfg,
                    duration=dur,
                    plant=plant.value if plant else None,
                    progress=progress,
                    observer=publisher,
                    pace=(1.0 if view else 0.0) if pace is None else pace,
                    on_start=report.prepare,  # the same layout again (a no-op), or the real one
                )
            except ConfigError as exc:
                _fail_config(exc)
                raise typer.Exit(EXIT_INVALID) from None
            except Exception as exc:  # building the plant/reference from a valid config failed
                from .errors import QpkinError

                if not isinstance(exc, QpkinError):
                    raise
                console.print(f"[bold red]run failed before the first tick:[/] {exc}", highlight=False)
                raise typer.Exit(EXIT_FAILED) from None
        report.submit(result, out / "report.png")
        for table in summary_tables(result.metrics):
            console.print(table)
        for line in summary_notes(result):
            console.print(line, highlight=False)
        try:
            paths = write_outputs(result, out, report)
        except KeyboardInterrupt:
            raise
        console.print("wrote " + ", ".join(str(p) for p in paths.values()), highlight=False)
        if publisher is not None:
            _finish_view(publisher, view, record, console)
        if result.interrupted:
            console.print(f"[yellow]interrupted after {result.log.ticks} ticks[/]; wrote what was computed")
            raise typer.Exit(EXIT_INTERRUPTED)
        if result.failure:
            console.print(f"[bold red]run failed:[/] {result.failure}", highlight=False)
            raise typer.Exit(EXIT_FAILED)
    except KeyboardInterrupt:
        _console(stderr=True).print("interrupted")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    finally:
        startup.close()
        signals.close()


def _no_view(console: Console, exc: ImportError) -> typer.Exit:
    """The exit of a view command when rerun is not installed."""
    console.print(f"[bold red]the view needs rerun:[/] pip install 'qpkin[view]' ({exc})", highlight=False)
    return typer.Exit(EXIT_FAILED)


class _TerminateAsInterrupt:
    """While active, SIGTERM stops ``qpkin run`` as Ctrl-C does (the loop ends, what was computed
    is written, exit 130), and a live view then stops too instead of staying up: the signal a
    supervisor or ``kill`` sends ends the whole command, the view's process included. The
    previous handler is put back on exit (the command may run inside another program)."""

    received = False

    def __enter__(self) -> _TerminateAsInterrupt:
        import signal

        type(self).received = False
        self._previous = signal.signal(signal.SIGTERM, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        import signal

        signal.signal(signal.SIGTERM, self._previous)

    @classmethod
    def _handle(cls, signum: int, frame: Any) -> None:
        cls.received = True
        raise KeyboardInterrupt


def _wait_for_ctrl_c() -> None:
    """Block until Ctrl-C (which returns normally)."""
    import time

    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass


def _start_view(
    cfg: Any, view: bool, record: Path | None, port: int, rate: float, console: Console
) -> Any:
    """The view's publisher of ``qpkin run --view/--record`` (started), or None."""
    if not view and record is None:
        return None
    try:
        from .view.publisher import ViewPublisher, spec_for_config
    except ImportError as exc:
        raise _no_view(console, exc) from None
    spec = spec_for_config(cfg, serve=(port, 0) if view else None, record=str(record) if record else None)
    publisher = ViewPublisher(spec, cfg.controller.dt, rate)
    publisher.start()
    if publisher.url:
        console.print(f"view: {publisher.url}", highlight=False, soft_wrap=True)
    return publisher


def _finish_view(publisher: Any, view: bool, record: Path | None, console: Console) -> None:
    """Flush the view; with --view keep serving until Ctrl-C (which then exits 0), unless the run
    was ended by SIGTERM (:class:`_TerminateAsInterrupt`)."""
    publisher.finish()
    if record is not None:
        console.print(f"recorded {publisher.sent} frames to {record} (play: rerun {record})", highlight=False)
    if not view or _TerminateAsInterrupt.received:
        publisher.stop()
        return
    console.print(f"the view stays up at {publisher.url} — Ctrl-C to stop", highlight=False, soft_wrap=True)
    try:
        _wait_for_ctrl_c()
    finally:
        publisher.stop()


_VALIDATE_HELP = """Check configuration files: exit 0 if all are valid, else 2 with one message per problem.

\b
Each message is "<field.path> (line N): <what is wrong>", e.g.
  tasks[0].gian (line 36): unknown key 'gian'; did you mean 'gain'? ...

\b
Example:
  qpkin validate configs/*.yaml
"""


@app.command("validate", help=_VALIDATE_HELP)
def validate_cmd(
    configs: Annotated[list[Path], typer.Argument(help="YAML files or packaged names.", show_default=False)],
) -> None:
    from . import config as cfgmod

    console = _console()
    bad = 0
    for c in configs:
        path = _resolve_config(c)
        try:
            cfg = cfgmod.load(path)
        except ConfigError as exc:
            _fail_config(exc)
            bad += 1
            continue
        console.print(
            f"ok {path} ({len(cfg.tasks)} tasks, {len(cfg.limits)} limits, "
            f"sha256 {cfg.hash and cfg.hash[:12]})",
            highlight=False,
        )
    if bad:
        raise typer.Exit(EXIT_INVALID)


_SCHEMA_HELP = """Print the JSON Schema of configuration files (generated from the pydantic models).

\b
Example (for editors with the YAML language server):
  qpkin schema > qpkin.schema.json
  # first line of a config:  # yaml-language-server: $schema=qpkin.schema.json
"""


@app.command("schema", help=_SCHEMA_HELP)
def schema_cmd() -> None:
    from .config import json_schema

    sys.stdout.write(json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n")


_SOLVERS_HELP = """List the installed QP solver backends (the values of controller.solver).

\b
Example:
  qpkin solvers
"""


@app.command("solvers", help=_SOLVERS_HELP)
def solvers_cmd() -> None:
    from .solvers import DEFAULT, available

    console = _console()
    for name in available():
        console.print(f"{name}{'  (default)' if name == DEFAULT else ''}", highlight=False)


_ROBOTS_HELP = """List the builtin robots (robot.builtin), or inspect a model file.

With --inspect PATH (an MJCF .xml or URDF .urdf file): what qpkin understood of it, the first
command to run on your own robot. The joints with their ranges and velocity limits and where
each came from, the couplings (mimic joints), the frames, the collision geometry per link, the
meshes that were left out, and the joints held at their reference pose.

\b
Examples:
  qpkin robots
  qpkin robots --inspect my_arm.urdf --package-dir ~/ws/src
  qpkin robots --inspect my_arm.urdf --joints shoulder,elbow,wrist
"""


def _range_text(lo: float, hi: float) -> str:
    if not (math.isfinite(lo) or math.isfinite(hi)):
        return "unlimited"
    return f"[{lo:.4g}, {hi:.4g}]"


def _print_summary(console: Console, s: Any) -> None:
    """Render a :class:`qpkin.robot.ModelSummary` as tables."""
    controlled = [j for j in s.joints if j.role == "controlled"]
    console.print(f"[bold]{s.name}[/bold]  {s.source}", highlight=False)
    console.print(
        f"{len(controlled)} controlled joints, {len(s.couplings)} couplings, {len(s.frames)} frames"
    )
    t = Table(title="Joints")
    for col in ("joint", "type", "role", "range", "range from", "v_max", "v_max from", "home"):
        t.add_column(col, overflow="fold")
    for j in s.joints:
        v = f"{j.v_max:.4g}" if math.isfinite(j.v_max) else "—"
        t.add_row(
            j.name,
            j.kind,
            j.role,
            _range_text(j.lower, j.upper),
            j.range_source,
            v,
            j.v_source,
            f"{j.home:.4g}",
        )
    console.print(t)
    if s.couplings:
        c = Table(title="Couplings (followers are not controlled; they follow their leader)")
        c.add_column("follower")
        c.add_column("leader")
        c.add_column("law", overflow="fold")
        for cp in s.couplings:
            c.add_row(cp.follower, cp.leader or "—", cp.describe())
        console.print(c)
    if s.held_multi_dof:
        console.print("Held at their reference pose: " + ", ".join(s.held_multi_dof), highlight=False)
    console.print("Frames: " + ", ".join(s.frames), highlight=False)
    g = Table(title="Collision geoms per link")
    g.add_column("link")
    g.add_column("geoms", overflow="fold")
    for link, geoms in s.collision_geoms.items():
        g.add_row(link, ", ".join(geoms))
    console.print(g if s.collision_geoms else "Collision geoms: none")
    if s.dropped_meshes:
        d = Table(title=f"Meshes left out ({len(s.dropped_meshes)})")
        d.add_column("mesh", overflow="fold")
        d.add_column("link")
        d.add_column("reason", overflow="fold")
        for m in s.dropped_meshes:
            d.add_row(m.uri, m.link, m.reason)
        console.print(d)
    for note in s.notes:
        console.print(f"note: {note}", highlight=False)


@app.command("robots", help=_ROBOTS_HELP)
def robots_cmd(
    inspect: Annotated[
        Path | None, typer.Option("--inspect", help="An MJCF (.xml) or URDF (.urdf) file to inspect.")
    ] = None,
    joints: Annotated[
        list[str] | None,
        typer.Option("--joints", help="The controlled joints (comma-separated or repeated); default: all."),
    ] = None,
    package_dir: Annotated[
        list[Path] | None,
        typer.Option("--package-dir", help="A folder searched first for package:// URIs (repeatable)."),
    ] = None,
) -> None:
    import warnings

    from .errors import ModelWarning, QpkinError
    from .robot import BUILTINS, Robot

    console = _console()
    if inspect is None:
        if joints or package_dir:
            _console(stderr=True).print("--joints and --package-dir need --inspect PATH", highlight=False)
            raise typer.Exit(EXIT_INVALID)
        t = Table(title="Builtin robots")
        for col in ("name", "DoF", "joints", "frames"):
            t.add_column(col, overflow="fold")
        for name in BUILTINS:
            r = Robot.builtin(name)
            t.add_row(name, str(r.n), ", ".join(r.joint_names), ", ".join(r.frames))
        console.print(t)
        return
    names = [j for arg in joints for j in arg.split(",") if j] if joints else None
    try:
        with warnings.catch_warnings():  # the summary shows the same information
            warnings.simplefilter("ignore", ModelWarning)
            robot = Robot.load(inspect, names, package_dirs=package_dir)
    except QpkinError as exc:
        _console(stderr=True).print(f"cannot load {inspect}: {exc}", highlight=False)
        raise typer.Exit(EXIT_INVALID) from None
    _print_summary(console, robot.summary())


_VIEW_HELP = """Serve the 3-D view of a served session (live) or of a recording (.rrd, with a time scrubber).

\b
Examples:
  qpkin view --address 127.0.0.1:50051 --session 3f2a9c0d1e4b5a69   # watch a session's telemetry
  qpkin view run.rrd                                                 # play a `qpkin run --record`
Open the printed address in a browser; Ctrl-C stops (exit 0). Needs qpkin[view].
"""


@app.command("view", help=_VIEW_HELP)
def view_cmd(
    recording: Annotated[
        Path | None, typer.Argument(help="A .rrd recording to play.", show_default=False)
    ] = None,
    address: Annotated[str | None, typer.Option("--address", help="host:port of a qpkin service.")] = None,
    session: Annotated[str | None, typer.Option("--session", help="The session id to watch.")] = None,
    model: Annotated[
        Path | None, typer.Option("--model", help="The robot's model file when it is not a builtin.")
    ] = None,
    port: Annotated[
        int, typer.Option("--port", min=0, max=65535, help="Port of the view's page (0: a free one).")
    ] = 9090,
    decimation: Annotated[
        int, typer.Option("--decimation", min=0, help="One frame every N ticks (0: the session's).")
    ] = 0,
) -> None:
    console = _console()
    if (recording is None) == (address is None or session is None):
        raise typer.BadParameter("give a RECORDING, or both --address and --session")
    try:
        from .view import recording as rec_mod
        from .view import session as session_mod
        from .view.publisher import free_port
    except ImportError as exc:
        raise _no_view(console, exc) from None
    from .errors import InvalidInput

    if recording is not None:
        web, grpc_port = port or free_port(), free_port()
        try:
            proc = rec_mod.serve_recording(recording, web, grpc_port)
        except InvalidInput as exc:
            raise typer.BadParameter(str(exc)) from None
        console.print(f"view: {rec_mod.recording_url(web, grpc_port)}", highlight=False, soft_wrap=True)
        try:
            raise typer.Exit(proc.wait())
        except KeyboardInterrupt:
            proc.terminate()
            proc.wait(10)
            raise typer.Exit(EXIT_OK) from None
    import grpc

    def ready(url: str) -> None:
        console.print(f"view: {url}", highlight=False, soft_wrap=True)

    try:
        frames = session_mod.watch(str(address), str(session), port, model, decimation, on_ready=ready)
        console.print(f"the session's telemetry ended after {frames} frames; the view stays up — Ctrl-C",
                      highlight=False)
        _wait_for_ctrl_c()
    except KeyboardInterrupt:
        raise typer.Exit(EXIT_OK) from None
    except InvalidInput as exc:
        raise typer.BadParameter(str(exc)) from None
    except grpc.RpcError as exc:
        console.print(f"[bold red]the service refused:[/] {exc.code().name}: {exc.details()}",
                      highlight=False)
        raise typer.Exit(EXIT_FAILED) from None


def _service_commands() -> Any:
    try:
        from .service import commands
    except ImportError as exc:
        _console(stderr=True).print(f"the qpkin service is not available: {exc}", highlight=False)
        raise typer.Exit(EXIT_FAILED) from None
    return commands


_SERVE_HELP = """Start the gRPC service (and a Prometheus metrics endpoint).

\b
Example:
  qpkin serve --config configs/panda_circle.yaml --port 50051 --metrics-port 9100
  qpkin serve --realtime          # SCHED_FIFO 50 and CPU latency 0 µs (see docs/service.md)
  qpkin serve --udp 50052 --uds /run/qpkin/tick.sock   # the datagram tick path
  qpkin serve --host 0.0.0.0 --tls-cert srv.pem --tls-key srv.key --auth-token-file token

Binds 127.0.0.1 unless --host says otherwise; config uploads are refused unless
--allow-config-upload (docs/service.md, "Security").
"""




@app.command("serve", help=_SERVE_HELP)
def serve_cmd(
    config: Annotated[Path | None, typer.Option("--config", help="Default session config (YAML).")] = None,
    host: Annotated[
        str, typer.Option("--host", envvar="QPKIN_HOST", help="Address to listen on (env QPKIN_HOST).")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", min=0, max=65535, help="gRPC port.")] = 50051,
    metrics_port: Annotated[
        int, typer.Option("--metrics-port", min=0, max=65535, help="Prometheus port.")
    ] = 9100,
    realtime: Annotated[
        bool,
        typer.Option(
            "--realtime/--no-realtime",
            envvar="QPKIN_REALTIME",
            help="SCHED_FIFO threads and a CPU wake-up latency request; needs CAP_SYS_NICE and "
            "/dev/cpu_dma_latency, else a warning (env QPKIN_REALTIME).",
        ),
    ] = False,
    rt_priority: Annotated[
        int, typer.Option("--rt-priority", min=1, max=99, help="SCHED_FIFO priority with --realtime.")
    ] = 50,
    cpu_latency_us: Annotated[
        int,
        typer.Option(
            "--cpu-latency-us",
            min=-1,
            max=2**31 - 1,
            help="CPU wake-up latency request with --realtime, µs (-1: none).",
        ),
    ] = 0,
    cpus: Annotated[
        str | None,
        typer.Option(
            "--cpus", envvar="QPKIN_CPUS", help="Run the server's threads on these CPUs, e.g. 1 or 0,2."
        ),
    ] = None,
    udp: Annotated[
        int | None,
        typer.Option("--udp", min=0, max=65535, envvar="QPKIN_UDP",
                     help="Datagram tick path on this UDP port (0: any free; env QPKIN_UDP)."),
    ] = None,
    uds: Annotated[
        str | None, typer.Option("--uds", help="Datagram tick path on this Unix datagram socket.")
    ] = None,
    busy_poll_us: Annotated[
        int,
        typer.Option("--busy-poll-us", min=0, max=100_000,
                     help="Datagram threads poll this long (µs) after each tick before blocking: "
                     "lower latency for a CPU core (0: off; docs/service.md)."),
    ] = 0,
    tls_cert: Annotated[Path | None, typer.Option("--tls-cert", help="TLS certificate chain (PEM).")] = None,
    tls_key: Annotated[Path | None, typer.Option("--tls-key", help="TLS private key (PEM).")] = None,
    tls_client_ca: Annotated[
        Path | None, typer.Option("--tls-client-ca", help="CA of client certificates: mutual TLS (PEM).")
    ] = None,
    auth_token_file: Annotated[
        Path | None,
        typer.Option("--auth-token-file", help="Require this shared token (metadata authorization: Bearer)."),
    ] = None,
    allow_config_upload: Annotated[
        bool,
        typer.Option("--allow-config-upload", help="Accept uploaded configs (files only from --model-dir)."),
    ] = False,
    model_dir: Annotated[
        Path | None, typer.Option("--model-dir", help="Where uploaded configs may name model files.")
    ] = None,
) -> None:
    commands = _service_commands()
    try:
        tuning = commands.realtime_tuning(realtime, rt_priority, cpu_latency_us, cpus)
        opts = commands.server_options(udp, uds, tls_cert, tls_key, tls_client_ca, auth_token_file,
                                       allow_config_upload, model_dir, busy_poll_us)
    except ValueError as exc:  # InvalidInput, or options that do not fit together
        raise typer.BadParameter(str(exc)) from None
    code = commands.serve(config, host, port, metrics_port, tuning, **opts)
    raise typer.Exit(int(code))


_HEALTH_HELP = """Ask a running service whether it is serving (exit 0 if so).

\b
Example:
  qpkin health --host 127.0.0.1 --port 50051 --timeout 2
"""


@app.command("health", help=_HEALTH_HELP)
def health_cmd(
    host: Annotated[str, typer.Option("--host", help="Service address.")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", min=0, max=65535, help="gRPC port.")] = 50051,
    timeout: Annotated[float, typer.Option("--timeout", min=0.0, help="Seconds to wait.")] = 2.0,
    tls_ca: Annotated[
        Path | None, typer.Option("--tls-ca", help="Speak TLS; the CA of the server's certificate (PEM).")
    ] = None,
    tls_cert: Annotated[
        Path | None, typer.Option("--tls-cert", help="Client certificate (mutual TLS).")
    ] = None,
    tls_key: Annotated[Path | None, typer.Option("--tls-key", help="Client key (mutual TLS).")] = None,
) -> None:
    code = _service_commands().health(host, port, timeout, tls_ca, tls_cert, tls_key)
    raise typer.Exit(int(code))


def _batch_commands() -> Any:
    try:
        from .batch import commands
    except ImportError as exc:
        _console(stderr=True).print(
            f"qpkin batch needs the batch extra (pip install 'qpkin[batch]'): {exc}", highlight=False
        )
        raise typer.Exit(EXIT_FAILED) from None
    return commands


_BATCH_HELP = """Run a configuration over many trajectory files on Ray; resumable, with a summary.

INPUTS are files or globs: waypoints CSVs (t,x,y,z,qw,qx,qy,qz, driving trajectory.task) or
multi-task CSVs (t,<task>.<key>,...). Each file runs exactly as `qpkin run` would; outputs go
to OUT/runs/<point>/<file>/ (trajectory.parquet, metrics.json, config.yaml), with
OUT/summary.parquet, summary.md and report.png for the batch. See docs/batch.md.

\b
Examples:
  qpkin batch configs/panda_circle.yaml 'data/*.csv' --out out --workers 2
  qpkin batch cfg.yaml d/*.csv --out sweep --set tasks.tcp.gain=10,25,50 --set controller.solver=daqp,proxqp
  qpkin batch cfg.yaml 'data/**/*.csv' --out out --address auto     # an existing Ray cluster

Exit codes: 0 all ok, 1 some file failed (the rest completed), 2 invalid config/usage, 130 interrupted.
"""


@app.command("batch", help=_BATCH_HELP)
def batch_cmd(
    config: Annotated[Path, typer.Argument(help="YAML file or packaged name.", show_default=False)],
    inputs: Annotated[list[str], typer.Argument(help="Trajectory files or globs.", show_default=False)],
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("qpkin-batch"),
    workers: Annotated[
        int | None, typer.Option("--workers", min=1, help="Local Ray workers (default: all CPUs).")
    ] = None,
    address: Annotated[
        str | None, typer.Option("--address", help="An existing Ray cluster: auto or ray://HOST:PORT.")
    ] = None,
    sets: Annotated[
        list[str] | None, typer.Option("--set", help="Sweep PATH=V1,V2,... (repeatable; the grid).")
    ] = None,
    task: Annotated[str | None, typer.Option("--task", help="Task a waypoints CSV drives.")] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", min=1e-6, help="Run length in s (default: each file's).")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Redo files already done.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or header.")] = False,
) -> None:
    commands = _batch_commands()
    code = commands.batch(
        _resolve_config(config),
        inputs,
        out,
        workers,
        address,
        sets or [],
        task,
        duration,
        force,
        quiet,
        _console(),
    )
    raise typer.Exit(int(code))


_REACH_HELP = """Reachability and manipulability map of a frame over a grid of positions, on Ray.

Newton-Raphson IK (qpkin.laws.newton_raphson_ik) from several seeds per cell; a cell is
reachable when a solution converges inside the joint limits. Writes OUT/reach.parquet and
OUT/reach.png. See docs/batch.md.

\b
Examples:
  qpkin reach configs/panda_circle.yaml --frame tcp --grid x=0.2:0.8:25 --grid y=-0.5:0.5:41 --grid z=0.4
  qpkin reach planar3r --frame tcp --grid x=-0.9:0.9:61 --grid y=-0.9:0.9:61 --grid z=0 --orientation free
"""


@app.command("reach", help=_REACH_HELP)
def reach_cmd(
    config: Annotated[Path, typer.Argument(help="YAML file or packaged name.", show_default=False)],
    frame: Annotated[str, typer.Option("--frame", help="The frame whose position is mapped.")] = "tcp",
    grid_spec: Annotated[
        list[str] | None,
        typer.Option("--grid", help="AXIS=START:STOP:N or AXIS=VALUE, for x, y and z (m, world)."),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("qpkin-reach"),
    orientation: Annotated[
        str,
        typer.Option(
            "--orientation", help="fixed: the frame's orientation at robot.q0; free: position only."
        ),
    ] = "fixed",
    seeds: Annotated[int, typer.Option("--seeds", min=1, help="IK seeds per cell.")] = 16,
    workers: Annotated[int | None, typer.Option("--workers", min=1, help="Local Ray workers.")] = None,
    address: Annotated[str | None, typer.Option("--address", help="An existing Ray cluster.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    commands = _batch_commands()
    code = commands.reach(
        _resolve_config(config),
        frame,
        grid_spec or [],
        out,
        orientation,
        seeds,
        workers,
        address,
        quiet,
        _console(),
    )
    raise typer.Exit(int(code))


def main() -> None:
    """Entry point of the ``qpkin`` script."""
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
