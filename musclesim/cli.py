"""The ``musclesim`` command line.

Subcommands register themselves in :data:`COMMANDS` as ``name -> (add_arguments, run)``; add one
(e.g. ``musclesim cmj ...``) by writing the two functions and one entry. ``run`` returns the exit
status; errors are reported by :func:`musclesim.errors.guarded` (one line, status 2 for bad input).

    musclesim replay RESULTS [--html out.html] [--speed S] [--fps F] [--model model.toml]
    musclesim cmj [--out DIR] [--nodes W] [--quick] [--resume] [--bang-bang] [--starts N] [--seed S]
    musclesim sit-to-stand [--criteria energy,force-rate,effort] [--out DIR] [--meshes 20,40,80]
    musclesim export-osim [--model MODEL.toml] [--limit-forces] OUT.osim
"""

from __future__ import annotations

import argparse
import logging
import signal
import time
from collections.abc import Callable, Sequence

from .errors import UsageError, guarded


# --- replay ------------------------------------------------------------------------------------
def _replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("results", metavar="RESULTS",
                   help="results folder holding trajectories.csv or one .sto written by "
                        "musclesim, or such a file itself")
    p.add_argument("--html", metavar="OUT.html",
                   help="write a self-contained HTML replay here instead of starting a server")
    p.add_argument("--speed", type=float, default=1.0,
                   help="playback rate, 1 = real time (default), 0.25 = four times slower")
    p.add_argument("--fps", type=float, default=60.0,
                   help="animation frames per second of playback (default 60)")
    p.add_argument("--model", metavar="MODEL.toml",
                   help="model file the trajectory belongs to (default: the shipped jumper)")
    p.add_argument("--open", action="store_true",
                   help="open the replay in the default web browser")


def _replay(args: argparse.Namespace) -> int:
    from .model.model import load_model
    from .results import io, replay

    if args.speed <= 0:
        raise UsageError(f"--speed must be positive, got {args.speed}")
    if args.fps <= 0:
        raise UsageError(f"--fps must be positive, got {args.fps}")
    from .results.study import recorded_model

    path = io.find_trajectory(args.results)
    model = recorded_model(load_model(args.model), path)  # a seated task's seat and wraps
    traj = io.read_trajectory(path, model)
    if args.html:
        out = replay.write_html(model, traj, args.html, speed=args.speed, fps=args.fps,
                                title=f"musclesim replay: {path.name}")
        print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB); open it in a browser, "
              f"append #t=<seconds> to see one instant")
        if args.open:
            import webbrowser

            webbrowser.open(out.resolve().as_uri())
        return 0
    vis = replay.serve(model, traj, speed=args.speed, fps=args.fps, open_browser=args.open)
    print(f"replaying {path} ({traj.t[-1] - traj.t[0]:.3f} s at speed {args.speed:g}) at "
          f"{vis.url()}\nthe animation plays when the page opens; replay it from the "
          "Animations panel. Ctrl-C to stop the server.", flush=True)
    def _stop(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _stop)  # `kill` stops the server too
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("stopped")
    finally:
        signal.signal(signal.SIGTERM, previous)
        replay.stop_server(vis)
    return 0


# --- cmj ---------------------------------------------------------------------------------------
def _cmj_arguments(p: argparse.ArgumentParser) -> None:
    from .tasks.cmj.run import add_arguments

    add_arguments(p)


def _cmj(args: argparse.Namespace) -> int:
    from .tasks.cmj.run import run

    return run(args)


# --- sit-to-stand ------------------------------------------------------------------------------
def _sts_arguments(p: argparse.ArgumentParser) -> None:
    from .tasks.sit_to_stand.command import add_arguments

    add_arguments(p)


def _sts(args: argparse.Namespace) -> int:
    from .tasks.sit_to_stand.command import run

    return run(args)


# --- export-osim -------------------------------------------------------------------------------
def _export_osim_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", metavar="OUT.osim", help="OpenSim 4 model file to write")
    p.add_argument("--model", metavar="MODEL.toml",
                   help="model file to export (default: the shipped jumper)")
    p.add_argument("--limit-forces", action="store_true",
                   help="add a CoordinateLimitForce at each coordinate's range ends (not part "
                   "of musclesim's model; musclesim's importer does not read it back)")


def _export_osim(args: argparse.Namespace) -> int:
    from .exchange.osim_export import export_osim
    from .model.model import load_model

    out = export_osim(load_model(args.model), args.out, limit_forces=args.limit_forces)
    print(f"wrote {out}; open it in OpenSim 4 (coordinates mtp, ankle, knee, hip equal "
          "musclesim's q; musclesim.load_model reads it back)")
    return 0


COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None],
                          Callable[[argparse.Namespace], int]]] = {
    "replay": ("replay a trajectory in a browser (meshcat server or self-contained HTML)",
               _replay_arguments, _replay),
    "cmj": ("solve the maximum-height countermovement jump and write its results "
            "(summary.json, CSV/.sto, Figs. 5-8, replay.html)", _cmj_arguments, _cmj),
    "sit-to-stand": ("rise from a chair with three criteria side by side (energy, force-rate, "
                     "effort) and write each audited result", _sts_arguments, _sts),
    "export-osim": ("write a model as an OpenSim 4 model file (.osim)", _export_osim_arguments,
                    _export_osim),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(prog="musclesim", description="musclesim command line")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress (INFO)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (help_text, add_arguments, run) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_arguments(p)
        p.set_defaults(run=run)
    return parser


def _has_checkpoints(args: argparse.Namespace) -> bool:
    """Whether an interrupted ``cmj`` left checkpoints to resume from (multi-start workers keep
    none)."""
    if args.command != "cmj":
        return False
    from .tasks.cmj.run import has_checkpoints

    return has_checkpoints(args.out)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``musclesim`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    # one line and the same status as every entry point: 2 bad input, 1 a failed run, 3 a
    # failed audit, 130 Ctrl-C (errors.guarded)
    return guarded(f"musclesim {args.command}", lambda: args.run(args),
                   resumable=lambda: _has_checkpoints(args))


if __name__ == "__main__":
    raise SystemExit(main())
