"""One run with all its files: the orchestration ``seasnake run`` and the server's run worker
share.

``execute_run(spec, world, out_dir, robot=...)`` runs the mission (``runner.run_mission``) and
writes its outputs (``outputs.write_run_outputs``: recording, summary, CSV, MCAP with the
robot the mission names, plots, geodetic exports). recording.npz and summary.json are always
written when they can be, even if an export or a plot fails; a run whose outputs are not all
there did not complete: its status becomes ``failed`` with the output error as the reason.
Planning errors are raised before anything is simulated or written.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from seasnake.mission.recording import write_atomic
from seasnake.mission.runner import Progress, RunResult, run_mission
from seasnake.mission.settings import RunnerSettings
from seasnake.mission.spec import MissionSpec
from seasnake.mission.status import RunStatus
from seasnake.mission.world import World
from seasnake.robot.model import RobotModel


@dataclass(frozen=True, eq=False)
class ExecutedRun:
    """A run and its files. status, reason, summary: the run's, or ``failed`` with the output
    error (also in ``summary['outputs_error']``) when its files could not all be written.
    files: the names of the files in the output folder."""

    result: RunResult
    status: RunStatus
    reason: str | None
    summary: dict
    files: tuple[str, ...]
    outputs_error: str | None

    @property
    def ok(self) -> bool:
        return self.status == RunStatus.COMPLETED


def describe_write_error(exc: BaseException) -> str:
    """An output write error without paths: 'No space left on device (ENOSPC) writing
    recording.npz'."""
    import errno

    if isinstance(exc, OSError):
        code = errno.errorcode.get(exc.errno, str(exc.errno)) if exc.errno is not None else None
        what = exc.strerror or str(exc) or type(exc).__name__
        name = Path(str(exc.filename)).name if exc.filename else None
        return what + (f" ({code})" if code else "") + (f" writing {name}" if name else "")
    return f"{type(exc).__name__}: {exc}"


def write_outputs(result: RunResult, out_dir: Path, robot: RobotModel, world: World, spec: MissionSpec, *,
                  plots: bool = True, check: Callable[[str], None] = lambda stage: None) -> tuple[list[str], str | None]:
    """The run's files in ``out_dir``; ``check(stage)`` is called before and between files (it
    may raise to stop writing). Returns (file names, error of the full set or None)."""
    from seasnake.mission.outputs import summary_json, write_run_outputs

    out_dir.mkdir(parents=True, exist_ok=True)
    err = None
    try:
        mesh = world.terrain.mesh if world.terrain is not None else None
        write_run_outputs(result, out_dir, robot=robot, terrain_mesh=mesh, spec=spec, plots=plots, progress=check)
    except Exception as exc:  # keep the recording even if an export or a plot fails
        err = f"outputs: {describe_write_error(exc)}"
    try:
        if not (out_dir / "recording.npz").is_file():
            check("recording")
            result.recording.save_npz(out_dir / "recording.npz")
        if not (out_dir / "summary.json").is_file():
            check("summary")
            write_atomic(out_dir / "summary.json", summary_json(result.summary, result.recording.meta))
    except OSError as exc:
        err = err or f"outputs: {describe_write_error(exc)}"
    names = sorted(p.name for p in out_dir.iterdir() if p.is_file() and not p.name.startswith("."))
    return names, err


def execute_run(
    spec: MissionSpec,
    world: World,
    out_dir: str | Path,
    *,
    robot: RobotModel,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    plots: bool = True,
    check: Callable[[str], None] = lambda stage: None,
    say: Callable[[str], None] = lambda stage: None,
    settings: RunnerSettings = RunnerSettings(),
) -> ExecutedRun:
    """Run ``spec`` over ``world`` with ``robot`` (the one the mission names, resolved by the
    caller) and write every output into ``out_dir``. progress, cancel: as ``run_mission``;
    check(stage): called before and between the files (raise to write nothing more: the worker
    stops when its run or server is gone); say(stage): told which file is being written."""
    result = run_mission(spec, world=world, robot=robot, progress=progress, cancel=cancel, settings=settings)

    def between(stage: str) -> None:
        check(stage)
        say(stage)

    check("start")
    files, err = write_outputs(result, Path(out_dir), robot, world, spec, plots=plots, check=between)
    summary = dict(result.summary)
    status, reason = result.status, result.reason
    if status == RunStatus.CANCELLED and not reason:
        reason = "cancelled"
    if err is not None:
        summary["outputs_error"] = err
        reason = err if status == RunStatus.COMPLETED else f"{reason or status}; {err}"
        status = RunStatus.FAILED
    return ExecutedRun(result, status, reason, summary, tuple(files), err)
