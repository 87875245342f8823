"""Mutate STEP files (tests/mutations.py's five kinds) and count what loading each copy ends in.

    python bench/crash_hunt.py [--per-kind 20] [--seed 0] [--source F.step] [--shared] [--keep DIR]

Sources: ``--source`` files (default examples/mounting_plate.step, cadgrasp's own part), plus with ``--shared`` the small parts
of ../shared/cad (under 60 kB). Every copy is loaded (read, mass properties, mesh) in an isolated
child, so a crash ends the child only. Prints per kind: ok, bad input (one-line error), reader crash,
other crash, time limit; ``--keep DIR`` saves the copies that crashed the reader.
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tests"))

from mutations import KINDS, mutate  # noqa: E402

from cadgrasp.core.errors import InputError  # noqa: E402
from cadgrasp.batch.isolated import CRASH_WHILE_READING, ChildCrashed, run_isolated  # noqa: E402


def load(path: str) -> str:
    from cadgrasp.part.model import load_part

    part = load_part(path, allow_assembly=True)
    return f"{len(part.mesh.faces)} triangles"


def outcome(path: str, time_limit: float) -> tuple[str, str]:
    try:
        return "ok", run_isolated(load, path, time_limit_s=time_limit, subject=path)
    except InputError as error:
        if error.message == CRASH_WHILE_READING:
            return "reader crash", str(error)
        if "--time-limit" in error.message:
            return "time limit", str(error)
        return "bad input", str(error)
    except ChildCrashed as error:
        return "other crash", str(error)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-kind", type=int, default=20, help="copies per kind and source file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--shared", action="store_true", help="also mutate the small parts of ../shared/cad")
    parser.add_argument("--keep", help="folder to copy the files that crashed the reader into")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--source", action="append", help="STEP file to mutate (repeatable; default "
                                                          "examples/mounting_plate.step)")
    args = parser.parse_args()

    sources = [Path(s) for s in args.source or [ROOT / "examples" / "mounting_plate.step"]]
    shared = ROOT.parent / "shared" / "cad"
    if args.shared and shared.is_dir():
        sources += sorted(p for p in shared.iterdir()
                          if p.suffix.lower() in (".step", ".stp") and p.stat().st_size < 60_000)
    counts = collections.defaultdict(collections.Counter)
    messages = collections.defaultdict(collections.Counter)
    with tempfile.TemporaryDirectory() as scratch:
        for source in sources:
            data = source.read_bytes()
            for kind in KINDS:
                for k in range(args.per_kind):
                    seed = args.seed * 100_000 + k
                    name = f"{source.stem}__{kind}_{seed}.step"
                    path = os.path.join(scratch, name)
                    Path(path).write_bytes(mutate(data, kind, seed))
                    result, message = outcome(path, args.time_limit)
                    counts[kind][result] += 1
                    if result != "ok":
                        messages[kind][message.split(": ", 1)[-1][:90]] += 1
                    if result in ("reader crash", "other crash"):
                        print(f"{result}: {source.name} {kind} seed {seed} ({len(data)} -> "
                              f"{os.path.getsize(path)} bytes)", flush=True)
                        if args.keep:
                            os.makedirs(args.keep, exist_ok=True)
                            Path(args.keep, name).write_bytes(Path(path).read_bytes())
    classes = ("ok", "bad input", "reader crash", "other crash", "time limit")
    print(f"\n{len(sources)} source files, {args.per_kind} copies per kind each")
    print(f"{'kind':14s}" + "".join(f"{c:>14s}" for c in classes))
    for kind in KINDS:
        print(f"{kind:14s}" + "".join(f"{counts[kind][c]:14d}" for c in classes))
    total = sum(sum(c.values()) for c in counts.values())
    print(f"{'all':14s}" + "".join(f"{sum(counts[k][c] for k in KINDS):14d}" for c in classes) + f"   ({total} files)")
    for kind in KINDS:
        for message, n in messages[kind].most_common(4):
            print(f"  {kind}: {n} x {message}")


if __name__ == "__main__":
    main()
