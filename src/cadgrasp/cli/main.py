"""The ``cadgrasp`` command. Errors a user can fix print one line and exit 2; see the README."""
from __future__ import annotations

import argparse
import os
import sys

# The command's arrays are small (points by 3 x 3 frames): a BLAS thread pool gains nothing on
# them, and its idle threads spin for a while after each call, taking a core from the part's reader.
# Set before anything imports NumPy; a caller's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from cadgrasp import __version__  # noqa: E402
from cadgrasp.core.errors import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, CadGraspError  # noqa: E402

SUBCOMMANDS = ["plan", "tools", "simulate", "batch", "render", "view", "export", "serve", "pick"]


def build_parser() -> argparse.ArgumentParser:
    import importlib

    from cadgrasp.cli.parsing import Parser

    parser = Parser(prog="cadgrasp", description=__doc__)
    parser.add_argument("--version", action="version", version=f"cadgrasp {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"cadgrasp.cli.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    return _run(args)


def _run(args) -> int:
    """``args.run(args)``, its errors as one line and an exit code (see the README)."""
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers below, not at exit
        return code
    except CadGraspError as error:
        print(f"cadgrasp: error: {error}", file=sys.stderr)
        return error.exit_code
    except (ValueError, FileNotFoundError, PermissionError, IsADirectoryError) as error:
        # Raised by option validation and output paths: the user's to fix, not a bug.
        print(f"cadgrasp: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("cadgrasp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of our output went away (`cadgrasp tools --json | head -1`): it has what it
        # wanted. Point stdout at /dev/null so the interpreter's final flush does not fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except Exception as error:  # noqa: BLE001 - last resort: one line, not a traceback
        if args.debug or os.environ.get("CADGRASP_DEBUG"):
            raise
        print(f"cadgrasp: internal error: {type(error).__name__}: {error} (rerun with --debug)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
