"""Latency through the grasp service (``cadgrasp serve``) against a cold ``cadgrasp plan``, in one run.

    python bench/bench_serve.py [--parts DIR] [--repeat N] [--python PYTHON]

Starts ``cadgrasp serve`` on a Unix socket (the working tree, compiled to bytecode as an
installed package is) and, part by part over the part folder (default ``../shared/cad``) with the
four catalogue suction cups, times:

- a cold ``cadgrasp plan`` process (nothing of cadgrasp running before it);
- a *new part* request: ``POST /plan`` of a part the service has not read with these load options
  (each run uses another density, so each run's first request reads the part);
- a *cached part* request: the same request again (the service kept the part read);
- the imports a cold plan pays before it reads the part (``python -c "import ..."`` of the plan
  command and the modules the service's fork server holds imported, interpreter start included):
  what a served plan does not pay.

Request times are request-to-response wall seconds (upload, planning, answer) measured by the
client. The four measurements alternate part by part, so load from other work on the machine
falls on all alike; the load average before and after is printed. The targets: cached part
median at most 0.3 s; new part median at most the cold plan's median less the imports'.
"""
from __future__ import annotations

import argparse
import json
import os
import selectors
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_outputs import COLD, export_tree, find_parts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CUPS = ROOT / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"


def start_server(python: str, env: dict, socket_path: Path) -> subprocess.Popen:
    server = subprocess.Popen([python, "-m", "cadgrasp", "serve", "--socket", str(socket_path)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    with selectors.DefaultSelector() as selector:
        selector.register(server.stdout, selectors.EVENT_READ)
        if not selector.select(600):
            raise SystemExit("the service printed no ready line")
    line = server.stdout.readline().strip()
    if "listening on" not in line:
        raise SystemExit(f"the service did not start: {line!r}")
    print(line)
    return server


def served_seconds(url: str, part: Path, density: float) -> tuple[float, int]:
    """Request-to-response seconds of one ``POST /plan`` with the cups, and its status."""
    from cadgrasp.cli.serve.client import multipart, request

    body, content_type = multipart([("part_name", str(part)), ("options", json.dumps({"density": density}))],
                                   [("part", str(part), part.read_bytes()), ("tool_file", str(CUPS), CUPS.read_bytes())])
    t0 = time.perf_counter()
    status, _ = request(url, "POST", "/plan", body, {"Content-Type": content_type})
    return time.perf_counter() - t0, status


def process_seconds(command: list[str], env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, env=env, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", type=Path, default=ROOT.parent / "shared" / "cad")
    parser.add_argument("--repeat", type=int, default=1, help="runs over the parts (the median is over all)")
    parser.add_argument("--python", default=sys.executable, help="interpreter of the service and the plans")
    args = parser.parse_args()

    parts = find_parts([args.parts])
    print(f"{len(parts)} parts in {args.parts}; {os.cpu_count()} CPUs, load average before the run "
          f"{', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    times = {"cold plan": [], "imports": [], "new part": [], "cached part": []}
    refused = 0
    with tempfile.TemporaryDirectory(prefix="cadgrasp-serve-bench-") as tmp:
        tmp = Path(tmp)
        env = {**os.environ, **COLD, "PYTHONPATH": str(export_tree(None, tmp / "new"))}
        from cadgrasp.batch.isolated import PRELOAD

        # What a cold plan imports before it reads the part; the service's own warm-up (every
        # built-in family prepared) is more than a plan with four cups pays, so it is not counted.
        imports = [args.python, "-c", "import " + ", ".join(["cadgrasp.cli.plan", *PRELOAD])]
        server = start_server(args.python, env, tmp / "cadgrasp.sock")
        url = f"unix:{tmp / 'cadgrasp.sock'}"
        try:
            for run in range(args.repeat):
                density = 7.85 + 0.01 * run  # another cache key each run: its first request reads the part
                for part in parts:
                    plan = [args.python, "-m", "cadgrasp", "plan", str(part), "-o", str(tmp / "out.json"),
                            "--tools", str(CUPS), "--density", str(density)]
                    times["cold plan"].append(process_seconds(plan, env))
                    times["imports"].append(process_seconds(imports, env))
                    seconds, status = served_seconds(url, part, density)
                    times["new part"].append(seconds)
                    refused += status != 200
                    times["cached part"].append(served_seconds(url, part, density)[0])
        finally:
            server.send_signal(signal.SIGTERM)
            server.wait(120)
    print(f"load average after the run {', '.join(f'{v:.1f}' for v in os.getloadavg())}; "
          f"{refused // args.repeat} parts refused (timed all the same)")
    median = {name: statistics.median(values) for name, values in times.items()}
    print(f"{'':<14}{'median s':>10}{'max s':>9}")
    for name, values in times.items():
        print(f"{name:<14}{median[name]:>10.3f}{max(values):>9.2f}")
    budget = median["cold plan"] - median["imports"]
    print(f"cached part: median {median['cached part']:.3f} s (target <= 0.3 s)")
    print(f"new part: median {median['new part']:.3f} s; cold plan less the imports {budget:.3f} s")


if __name__ == "__main__":
    main()
