"""``lsdp``: the command line of lsdp-studio.

Commands (``lsdp COMMAND --help`` for each)::

    lsdp train FILES... --method lsdp|clsdp|dmp|ridge [--lambda1 L1] [--lambda2 L2]
               [--segment D] [--demo K] [--rate HZ] [--keep-partial] -o model.json
    lsdp policy fit FILES... [--context start|end|frame:NAME@T|FILE.csv] [--estimator auto|ridge|gp] -o POLICY.json
    lsdp policy query POLICY.json --context V1,V2,... [--extrapolate] -o model.json
    lsdp compare FILES... [--segment D] [--json]
    lsdp segment STREAM -d D -o DIR [--duration S] [--min-gap S] [--min-speed V]
    lsdp export MODEL [--robot wam7 | --urdf PATH [--joint-map MAP]] [--mount lab] [-o OUT] [--force]
    lsdp demo-data OUT [--seed N]            # .npz, .csv or SL .txt by extension
    lsdp serve [--host H] [--port P] [--store PATH] [--urdf PATH] [--listen HOST:PORT] [--zmq URL] [--watch DIR]
    lsdp replay FILE --to udp://HOST:PORT [--speed 1] [--loop]
    lsdp sim-robot [--port 9880] [--send HOST:PORT ...] [--plant pd|ideal] [--latency-ms MS] [--noise RAD]
    lsdp run MODEL --to udp://HOST:PORT [--speed S] [--record FILE.csv]
    lsdp list [--store PATH] [--json]
    lsdp improve MODEL --task FILE [--params top:K] [--method cma|pibb] [--rollouts N] [--seed S] -o OUT
    lsdp task check MODEL --task FILE [--json]
    lsdp robot add URDF --name NAME [--joints A,B,...] [--home Q1,...] [--to DIR] | list | show NAME

One module per command (``app/cli/<command>.py``), each with ``register(sub)``
adding its sub-parser and ``run(args)`` returning the exit code; shared
helpers are in :mod:`app.cli.common`. A new command is one module and one
line in :data:`COMMAND_MODULES`.

Exit codes: 0 success; 1 a user error (bad file, bad value, limit violation),
reported as one line on stderr without a traceback; 2 bad usage (argparse);
130 interrupted (Ctrl-C) without a model kept.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from app.cli.common import PROG, UserError, err, warn
from app.data.formats import RecordingError

__all__ = ["main", "build_parser", "UserError", "COMMAND_MODULES"]

#: ``lsdp`` sub-command -> module of :mod:`app.cli` that implements it (in ``lsdp --help`` order).
COMMAND_MODULES: dict[str, str] = {
    "train": "train",
    "compare": "compare",
    "segment": "segment",
    "export": "export",
    "rank": "rank",
    "demo-data": "demo_data",
    "publish": "publish",
    "sweep": "sweep",
    "improve": "improve",
    "task": "task",
    "policy": "policy",
    "serve": "serve",
    "replay": "replay",
    "sim-robot": "sim_robot",
    "run": "run",
    "list": "listing",  # not list.py: a submodule named list would shadow the builtin in this package
    "doctor": "doctor",
    "robot": "robot",
}


def _module(command: str) -> Any:
    return importlib.import_module(f"app.cli.{COMMAND_MODULES[command]}")


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``lsdp`` (without ``serve``'s own options)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Learn sparse, ranked movement primitives (LSDP / cLSDP) from joint-space "
                    "demonstrations, compare them with DMPs and ridge regression, and check them "
                    "against a robot's limits.",
        epilog="Exit codes: 0 ok, 1 user error (one line on stderr), 2 usage, 130 interrupted.",
    )
    try:
        from importlib.metadata import version as _dist_version

        version = _dist_version("lsdp-studio")
    except Exception:  # noqa: BLE001 - not installed (running from a source tree)
        version = "unknown"
    parser.add_argument("--version", action="version", version=f"%(prog)s {version}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMAND_MODULES:
        _module(command).register(sub)
    return parser


# --------------------------------------------------------------------------- entry point


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    warn(str(message))


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``lsdp``; returns the exit code (0 ok, 1 user error, 2 usage, 130 interrupted)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    old_show = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        if args_list and args_list[0] == "serve":
            return int(_module("serve").run_argv(args_list[1:]))
        parser = build_parser()
        try:
            args = parser.parse_args(args_list)
        except SystemExit as exc:
            return int(exc.code or 0) if not isinstance(exc.code, str) else 2
        run: Callable[[argparse.Namespace], int] = _module(args.command).run
        return run(args)
    except KeyboardInterrupt:
        print(file=sys.stderr)
        err("interrupted")
        return 130
    except (RecordingError, ValueError, OSError) as exc:  # PrimitiveError is a ValueError
        msg = str(exc)
        if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in msg:
            msg = f"{exc.filename}: {msg}"
        elif isinstance(exc, OSError) and exc.strerror:
            msg = f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
        err(msg or type(exc).__name__)
        return 1
    except Exception as exc:  # noqa: BLE001 - never a traceback for the user
        if os.environ.get("LSDP_DEBUG"):
            raise
        err(f"internal error: {type(exc).__name__}: {exc} (set LSDP_DEBUG=1 for a traceback)")
        return 1
    finally:
        warnings.showwarning = old_show
