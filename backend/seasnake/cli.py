"""The ``seasnake`` command: ``serve``, ``run``, ``validate``, ``bench``, ``envelope`` and
``mission check|schema|export|from-geojson``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _validate(args: argparse.Namespace) -> int:
    from seasnake.validation.report import write_report

    print(f"seasnake validate: running the thesis cases in both damping profiles, report in {args.out}/validation.md",
          flush=True)
    findings = write_report(Path(args.out), progress=lambda m: print(m, flush=True))
    for f in findings:
        status = "holds" if f.passed else ("does not hold, explained" if f.why else "DOES NOT HOLD")
        print(f"  [{f.profile}: {status}] {f.number}. {f.title}: {f.measured}")
    # a finding that does not hold for its stated physical reason is a measured result, not a failure
    unexplained = [f"{f.number} ({f.profile})" for f in findings if not f.explained]
    if unexplained:
        print(f"seasnake validate: findings {', '.join(unexplained)} do not hold for no known reason", file=sys.stderr)
        return 1
    held = sum(f.passed for f in findings)
    print(f"seasnake validate: {held} of {len(findings)} findings hold; the others do not for the reasons in the report")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from seasnake import bench

    figures = bench.run(only=args.only, quick=args.quick, progress=None if args.json else lambda m: print(f"bench: {m}", flush=True))
    if args.json:
        print(json.dumps(figures, indent=None, sort_keys=True))
    else:
        m = figures.pop("machine")
        print(f"machine: {m['machine']}, {m['cpu_count']} cores, Python {m['python']}, pinocchio {m['pinocchio']}")
        width = max(len(k) for k in figures)
        for k, v in figures.items():
            print(f"  {k:<{width}}  {v:.4g}" if isinstance(v, float) else f"  {k:<{width}}  {v}")
    return 0


def _mission_check(args: argparse.Namespace) -> int:
    from seasnake.mission.spec import MissionError, load_mission

    try:
        spec = load_mission(args.file)
    except MissionError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    kinds = ", ".join(seg.type for seg in spec.segments)
    print(f"{args.file}: valid mission '{spec.name}' (version {spec.version}, {len(spec.segments)} segments: {kinds})")
    return _mission_plan_check(args.file, spec)


def _mission_plan_check(file: str, spec) -> int:
    """Plan the mission against its terrain (when the terrain file resolves) and the flight
    envelope: print the planning error (exit 2) or the warnings."""
    from seasnake.errors import SeasnakeError
    from seasnake.mission.resolve import FileResolver
    from seasnake.mission.plan import plan_mission

    files = FileResolver(Path(file).resolve().parent)  # the CLI's: files relative to the mission file
    try:
        world = files.world(spec)
    except SeasnakeError as exc:
        print(f"{file}: not planned (the terrain does not resolve here: {exc})")
        return 0
    try:
        plan = plan_mission(spec, world, files.robot(spec))
    except SeasnakeError as exc:
        print(f"{file}: planning error: {exc}", file=sys.stderr)
        return 2
    where = f"against {world.label}" if world.label else "without a terrain"
    print(f"{file}: planned {where}: nominal {plan.duration_s:.0f} s, {len(plan.warnings)} warnings")
    names = {ps.index: ps.name for ps in plan.segments}
    for k, msg in plan.warnings:
        print(f"  warning: {names[k]}: {msg}")
    return 0


def _envelope(args: argparse.Namespace) -> int:
    import time

    from seasnake.control.envelope import default_directions, flight_envelope, parse_shape
    from seasnake.errors import SeasnakeError
    from seasnake.robot import build_model
    from seasnake.robot.spec import load_robot

    try:
        spec = load_robot(args.robot).with_hydrodynamics_profile(args.profile)
        robot = build_model(spec)
        shape = parse_shape(args.shape, robot.n_joints)
        bad = [k for k in args.failed if not 0 <= k < spec.n_thrusters]
        if bad:
            raise ValueError(f"--failed: thruster {bad[0]} is not in 0..{spec.n_thrusters - 1}")
        t0 = time.perf_counter()
        env = flight_envelope(robot, shape, tuple(args.failed), default_directions(args.step), margin=args.margin)
        elapsed = time.perf_counter() - t0
    except (SeasnakeError, ValueError) as exc:
        msg = str(exc)
        if msg.startswith("shape: "):
            msg = f"--shape: {msg[len('shape: '):]}"
        elif msg.startswith("shape") or "joint angle" in msg:
            msg = f"--shape: {msg}"
        elif msg.startswith("direction step"):
            msg = f"--step: {msg}"
        print(f"seasnake envelope: {msg}", file=sys.stderr)
        return 2
    png = None
    if args.out:
        from seasnake.mission.envelope_plot import write_envelope_png

        slug = env.shape if isinstance(env.shape, str) else "shape"
        slug += "".join(f"_T{k}" for k in env.failed) + f"_{env.profile}"
        png = write_envelope_png(env, Path(args.out) / f"envelope_{slug}.png")
    if args.json:
        d = env.as_dict()
        d["compute_time_s"] = elapsed
        d["png"] = None if png is None else str(png)
        print(json.dumps(d))
        return 0
    from seasnake.mission.envelope_plot import envelope_title

    def cell(v: float) -> str:
        return f">= {v:.3f}" if v >= env.cap_m_s - 1e-9 else f"{v:.3f}"

    print(envelope_title(env))
    print("directions relative to the level middle link 3: 0 deg forward, 90 deg starboard")
    print(f"  {'direction':>9}  {'speed through water':>19}  {'current held':>12}")
    print(f"  {'[deg]':>9}  {'[m/s]':>19}  {'[m/s]':>12}")
    for d, v, c in zip(env.directions_deg, env.speed_m_s, env.current_m_s):
        print(f"  {d:9.0f}  {cell(v):>19}  {cell(c):>12}")
    print(f"current held from every direction: {env.min_current_m_s:.3f} m/s (computed in {elapsed:.2f} s)")
    if png is not None:
        print(f"wrote {png}")
    return 0


def _mission_schema(args: argparse.Namespace) -> int:
    from seasnake.mission.spec import json_schema

    print(json.dumps(json_schema(), indent=2))
    return 0


class _ProgressBar:
    """One status line on stderr, redrawn in place: fraction, simulated time, ETA."""

    def __init__(self, stream=sys.stderr, width: int = 30):
        self.stream, self.width, self.last = stream, width, 0.0

    def __call__(self, p) -> None:
        import time

        now = time.monotonic()
        if now - self.last < 0.25 and p.fraction < 1.0:
            return
        self.last = now
        n = int(round(self.width * p.fraction))
        eta = "--" if p.eta_s is None else f"{p.eta_s:5.0f} s"
        self.stream.write(
            f"\r[{'#' * n}{'.' * (self.width - n)}] {100 * p.fraction:5.1f}%  sim {p.sim_time_s:7.1f} s  "
            f"segment {p.segment + 1}/{p.n_segments}  ETA {eta} "
        )
        self.stream.flush()

    def done(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _power_assumptions(a: dict) -> str:
    """The robot file's [power] figures behind the electrical energy, one line."""
    battery = "battery not given" if a.get("battery_wh") is None else f"battery {a['battery_wh']:g} Wh"
    return (f"thruster efficiency {a['thruster_efficiency']:g}, hotel load {a['hotel_load_w']:g} W,"
            f" propellers {a['propeller_diameter_m']:g} m, {battery}")


def _run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from seasnake.errors import SeasnakeError
    from seasnake.mission.execute import execute_run
    from seasnake.mission.resolve import FileResolver
    from seasnake.mission.spec import MissionError, load_mission

    try:
        spec = load_mission(args.mission)
        if args.terrain is not None:
            spec = spec.model_copy(update={"terrain": str(Path(args.terrain).resolve())})
        files = FileResolver(Path(args.mission).resolve().parent)  # files the CLI user named
        world = files.world(spec)
        robot = files.robot(spec)  # the mission's robot: the run and its exports
    except (MissionError, SeasnakeError) as exc:
        print(f"seasnake run: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / Path(args.mission).stem
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())  # Ctrl-C: cancel, keep the data
    bar = _ProgressBar()
    print(f"seasnake run: {spec.name!r} ({len(spec.segments)} segments), outputs in {out}", file=sys.stderr)
    written = []

    def say(stage: str) -> None:
        if not written:
            bar.done()
        written.append(stage)
        print(f"  writing {stage}", file=sys.stderr)

    try:
        run = execute_run(spec, world, out, robot=robot, progress=bar, cancel=stop.is_set, say=say)
    except SeasnakeError as exc:  # planning: nothing simulated
        bar.done()
        print(f"seasnake run: {exc}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGINT, previous)
    if not written:
        bar.done()
    s = run.summary
    rows = [
        ("status", str(run.status) + (f" ({run.reason})" if run.reason else "")),
        ("simulated", f"{s['duration_s']:.1f} s in {s['wall_time_s']:.1f} s ({_fmt(s['real_time_factor'])}x real time)"),
        ("distance", f"{s['distance_m']:.1f} m"),
        ("ideal propulsive energy", f"{s['energy_J'] / 3600:.1f} Wh (mean {_fmt(s['propulsive_power_mean_W'])} W)"),
        ("electrical energy", f"{s['electrical_energy_J'] / 3600:.1f} Wh (mean {_fmt(s['electrical_power_mean_W'])} W,"
         f" hotel {s['hotel_energy_J'] / 3600:.1f} Wh)"),
        ("  assumptions", _power_assumptions(s["power_assumptions"])),
        ("thrust impulse", f"{s['thrust_impulse_Ns']:.4g} N s"),
        ("coverage", "-" if s["coverage"] is None else f"{100 * s['coverage']:.1f} %"),
        ("min clearance", "-" if s["min_clearance_m"] is None else f"{s['min_clearance_m']:.2f} m"),
        ("cross-track RMS / max", f"{_fmt(s['cross_track_rms_m'])} / {_fmt(s['cross_track_max_m'])} m"),
        ("stand-off RMS / max", f"{_fmt(s['standoff_rms_m'])} / {_fmt(s['standoff_max_m'])} m"),
        ("collisions", str(s["collisions"])),
        ("saturation episodes", str(s["saturation_events"])),
        ("warnings", str(len(s["warnings"]))),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    for w in s["warnings"]:
        print(f"  warning: {w}")
    if run.outputs_error:
        print(f"seasnake run: {run.outputs_error}", file=sys.stderr)
    print(f"wrote {len(run.files)} files to {out}: {', '.join(run.files)}")
    return 0 if run.ok else 1


def _mission_export(args: argparse.Namespace) -> int:
    from seasnake.mission.geo import waypoints_to_geojson, waypoints_to_qgc_plan
    from seasnake.mission.spec import MissionError, load_mission

    try:
        spec = load_mission(args.file)
    except MissionError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    pts = [p for seg in spec.segments if seg.type == "waypoints" for p in seg.points_ned_m]
    if not pts:
        print(f"{args.file}: no waypoints segment to export", file=sys.stderr)
        return 2
    if spec.geodetic_origin is None:
        print(f"{args.file}: geodetic_origin: needed to export geodetic waypoints, the mission has none", file=sys.stderr)
        return 2
    import numpy as np

    P = np.asarray(pts, float)
    if args.geojson:
        Path(args.geojson).write_text(json.dumps(waypoints_to_geojson(P, spec.geodetic_origin, name=spec.name), indent=2))
    if args.plan:
        Path(args.plan).write_text(json.dumps(waypoints_to_qgc_plan(P, spec.geodetic_origin), indent=2))
    print(f"{args.file}: exported {len(P)} waypoints")
    return 0


def _mission_from_geojson(args: argparse.Namespace) -> int:
    from seasnake.mission.geo import GeoError, waypoints_from_geojson
    from seasnake.mission.spec import MissionError, dump_mission, parse_mission

    try:
        doc = json.loads(Path(args.file).read_text())
        pts, origin = waypoints_from_geojson(doc)
        spec = parse_mission({
            "version": 1, "name": args.name or Path(args.file).stem, "terrain": args.terrain,
            "geodetic_origin": origin.model_dump(),
            "start": {"position_ned_m": [float(x) for x in pts[0]]},
            "segments": [{"type": "waypoints", "points_ned_m": pts.tolist(), "speed_m_s": args.speed}],
        }, source=args.file)
    except (OSError, json.JSONDecodeError, GeoError, MissionError) as exc:
        print(f"{args.file}: {exc}", file=sys.stderr)
        return 2
    print(dump_mission(spec, "yaml"), end="")
    return 0


def _serve(args: argparse.Namespace) -> int:
    from seasnake.server.serve import ServeError, serve

    try:
        serve(host=args.host, port=args.port, viewer_port=args.viewer_port, data_dir=args.data_dir,
              allow_origins=args.allow_origin, recover=args.recover, cancel_grace_s=args.cancel_grace)
    except ServeError as exc:
        print(f"seasnake serve: {exc}", file=sys.stderr)
        return 2
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="seasnake", description="Underwater snake robot mission planner and simulator")
    sub = p.add_subparsers(dest="command", required=True)
    sv = sub.add_parser("serve", help="the web app: REST API, dashboard and 3D viewer (loopback by default)")
    sv.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    sv.add_argument("--port", type=int, default=8000, help="HTTP port of the API and dashboard (default 8000)")
    sv.add_argument("--viewer-port", type=int, default=8080, help="port of the viser 3D viewer (default 8080; 0 = any free port)")
    sv.add_argument("--data-dir", default=None, help="store folder (SQLite + files); default $SEASNAKE_DATA_DIR, else ~/.local/share/seasnake")
    sv.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="also accept requests from pages of ORIGIN (e.g. https://lab.example); repeatable. "
                         "Others are refused with 403 (the server's own addresses always work)")
    sv.add_argument("--recover", action="store_true",
                    help="rebuild the index (seasnake.sqlite) from the terrain and run folders on disk when it is "
                         "missing, empty or damaged; what cannot be understood is moved to quarantine/, never deleted")
    sv.add_argument("--cancel-grace", type=float, default=10.0, metavar="S",
                    help="seconds a cancelled run gets to stop before it is killed (default 10)")
    sv.set_defaults(func=_serve)
    r = sub.add_parser("run", help="simulate a mission file; writes the recording, exports, summary and plots")
    r.add_argument("mission", help="mission file (YAML or JSON)")
    r.add_argument("--terrain", default=None, help="terrain mesh to use instead of the mission's")
    r.add_argument("--out", default=None, help="output folder (default runs/<mission name>)")
    r.set_defaults(func=_run)
    v = sub.add_parser("validate", help="run the thesis case studies in both damping profiles and write docs/validation.md")
    v.add_argument("--out", default="docs", help="output folder (default: docs)")
    v.set_defaults(func=_validate)
    b = sub.add_parser("bench", help="speed figures on this machine (medians)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--only", default=None, help="one group: core, kernel, mission, exports, store, collision, planning, coverage, trajectory, los, camera, viewer")
    b.add_argument("--quick", action="store_true", help="a short core run only (for smoke tests)")
    b.set_defaults(func=_bench)
    e = sub.add_parser("envelope", help="flight envelope: highest speed through the water and current held, per direction")
    e.add_argument("--shape", default="straight", help="'straight' (default), 'U' or 8 comma-separated joint angles, deg")
    e.add_argument("--failed", type=int, nargs="+", default=[], metavar="K", help="failed thrusters (indices 0..11)")
    e.add_argument("--profile", default=None, choices=("physical", "thesis_eq260"), help="damping profile (default: the robot file's)")
    e.add_argument("--robot", default=None, help="robot TOML file (default: the bundled EELY500)")
    e.add_argument("--step", type=float, default=15.0, help="direction step, deg (divides 360; default 15)")
    e.add_argument("--margin", type=float, default=0.1, help="share of the thrust limits kept for control (default 0.1)")
    e.add_argument("--out", default=None, help="folder for the polar plot PNG")
    e.add_argument("--json", action="store_true", help="print the table as one JSON object")
    e.set_defaults(func=_envelope)
    m = sub.add_parser("mission", help="mission files: check one, print the JSON Schema")
    msub = m.add_subparsers(dest="mission_command", required=True)
    mc = msub.add_parser("check", help="validate a mission file (YAML or JSON) and plan it against its terrain and the flight envelope")
    mc.add_argument("file")
    mc.set_defaults(func=_mission_check)
    ms = msub.add_parser("schema", help="print the mission JSON Schema")
    ms.set_defaults(func=_mission_schema)
    me = msub.add_parser("export", help="export a mission's waypoints as GeoJSON and/or a QGroundControl .plan")
    me.add_argument("file")
    me.add_argument("--geojson", default=None, help="GeoJSON output file")
    me.add_argument("--plan", default=None, help="QGroundControl .plan output file")
    me.set_defaults(func=_mission_export)
    mg = msub.add_parser("from-geojson", help="print a waypoints mission (YAML) from a GeoJSON LineString/Points file")
    mg.add_argument("file")
    mg.add_argument("--terrain", default=None)
    mg.add_argument("--name", default=None)
    mg.add_argument("--speed", type=float, default=0.5, help="cruise speed, m/s")
    mg.set_defaults(func=_mission_from_geojson)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
