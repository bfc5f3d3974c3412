"""The ``dac`` command: metric depth for any camera, evaluation, training, the model zoo, a demo.

Subcommands::

    dac predict INPUT... --camera CAMERA [--weights W] [--pitch-deg P --roll-deg R] -o OUT/
                        (INPUT: images, folders, globs, videos; torchrun -m dac_models predict shards them)
    dac demo [--weights W | --random-init] [--size small|medium|large] [-o OUT/]
    dac demo --weights W --image IMG --camera CAMERA [--depth GT --depth-scale S] [-o OUT/]
    dac models [--json] [--pretrained]
    dac download NAME... [--force]
    dac eval ...        (dac_models.evaluate.main)
    dac train ...       (dac_models.train.main)
    dac export CHECKPOINT [-o WEIGHTS.safetensors]
    dac serve [--host 127.0.0.1] [--port 7860] [--weights W]   (the local web demo; needs the web extra)

``CAMERA`` is a camera file in any format camgeo reads, or ``example:NAME`` for one of
camgeo's embedded example cameras (``camgeo examples``).  Exit status: 0 on success, 2 on a
usage error, 1 when an input, a checkpoint or a step fails (the message names it; a missing
optional package is named with the pip extra that installs it, ``camgeo-dac[models]``), 141
when the reader of the output has gone (``dac models | head``).  Every error is one line on
stderr; ``dac --debug COMMAND ...`` shows the traceback.  ``dac --version`` prints the
installed version.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any, Optional, Sequence

from camgeo._extras import missing_module
from camgeo.cli._util import ArgumentParser, package_version, run_command, wants_debug

from . import demo, models, predict, serve

__all__ = ["main", "build_parser"]

_PASSTHROUGH = {"eval": "dac_models.evaluate", "train": "dac_models.train"}


def _passthrough(name: str, argv: Sequence[str], debug: bool = False) -> int:
    modname = _PASSTHROUGH[name]
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        if exc.name == modname:
            print(f"dac {name}: not available: the module {modname} is not part of this installation yet",
                  file=sys.stderr)
            return 1
        if missing_module(exc) is None or debug:
            raise
        return run_command(f"dac {name}", _raise, exc)  # its one line: the extra that installs the module
    fn = getattr(mod, "main", None)
    if not callable(fn):
        print(f"dac {name}: not available: {modname} has no main(argv)", file=sys.stderr)
        return 1
    # the module's main reports its own errors; this catches what escapes it (e.g. its imports)
    return run_command(f"dac {name}", lambda a: fn(list(a)), list(argv), debug=debug or wants_debug(argv))


def _raise(exc: BaseException) -> int:
    raise exc


#: The built-in subcommands; any other name is looked up among the plugins' commands.
BUILTIN_COMMANDS = ("predict", "demo", "models", "download", "export", "serve", *_PASSTHROUGH)


def _wants_plugins(rest: Sequence[str]) -> bool:
    """Whether the command line needs the plugins' subcommands: a name that is no built-in one, or
    the top-level help (which lists them).  Built-in commands start without loading any plugin."""
    head = next((a for a in rest if a != "--debug"), None)
    return head is None or head in ("-h", "--help") or (not head.startswith("-") and head not in BUILTIN_COMMANDS)


def _add_plugin_commands(sub: Any) -> None:
    """One sub-parser per command registered by a plugin (``registry.register_command``)."""
    from ..registry import get_registry

    for e in get_registry().entries("command"):
        add_arguments, run = e.obj
        sp = sub.add_parser(e.name, help=f"{e.description or e.name} [plugin {e.plugin}]",
                            description=e.description or None)
        add_arguments(sp)
        sp.set_defaults(func=run)


def build_parser(plugins: bool = False) -> argparse.ArgumentParser:
    """The argument parser of ``dac`` (``eval`` and ``train`` forward their arguments; with
    ``plugins``, the plugins' subcommands too)."""
    ap = ArgumentParser(prog="dac", description="Depth Any Camera: metric depth for any camera.")
    from .. import __version__

    ap.add_argument("--version", action="version", version=f"dac {package_version(__version__)}",
                    help="print the installed camgeo-dac version and exit")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    predict.add_parser(sub)
    demo.add_parser(sub)
    models.add_parsers(sub)
    serve.add_parser(sub)
    for name, mod in _PASSTHROUGH.items():
        sp = sub.add_parser(name, help=f"see 'dac {name} --help' ({mod}.main)", add_help=False)
        sp.add_argument("rest", nargs=argparse.REMAINDER)
    if plugins:
        _add_plugin_commands(sub)
    return ap


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``dac``; returns the exit status (``dac`` console script).

    Errors are one line on stderr (exit 2: usage, 1: while running); ``dac --debug ...``
    re-raises them with their traceback.
    """
    from ..weights.checkpoint import CheckpointError
    from ._common import FLAGS, CLIError

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = bool(argv) and argv[0] == "--debug"
    rest = argv[1:] if debug else argv
    if rest and rest[0] in _PASSTHROUGH:
        return _passthrough(rest[0], ([*rest[1:], "--debug"] if debug else rest[1:]), debug=debug)
    parser = build_parser(plugins=_wants_plugins(rest))
    args = parser.parse_args(argv)
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction) and a.dest == "command")
    sub = commands.choices[args.command]
    return run_command(f"dac {args.command}", args.func, args, debug=args.debug,
                       expected=(CLIError, CheckpointError, ValueError, TypeError, OSError), parser=sub, flags=FLAGS)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
