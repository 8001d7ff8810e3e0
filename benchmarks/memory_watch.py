"""Peak and trend of the resident memory of a command and all its child processes (a benchmark).

    python benchmarks/memory_watch.py [--interval 0.5] [--json FILE] -- vessel-cosim compare ... --out DIR

Runs the command, samples with psutil the resident set size (RSS) of its whole process tree
(the command plus its worker processes) every ``--interval`` seconds, and prints

* the peak RSS of the tree and of the main process (MiB),
* the tree's and the main process's RSS at 25 %, 50 %, 75 % and 100 % of the run, the growth of
  the main process from the first to the last quarter, and its growth over the middle of the run
  (the largest RSS in 60-80 % of the samples minus the largest in 10-30 %: start-up and the final
  figures left out); a long run whose memory is flat shows no growth beyond noise,
* the command's exit code and wall time.

``/usr/bin/time -v`` reports the largest single process only; this tool sums the tree, which
is what the machine has to hold. A sample misses processes that start and end within one
interval (not the case for the long-lived workers of ``tune`` and ``compare``).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import psutil

MIB = 1024.0 * 1024.0


def tree_rss(proc: psutil.Process) -> tuple[float, float, int]:
    """(tree RSS, main RSS, number of processes) in bytes, now."""
    try:
        main = proc.memory_info().rss
        children = proc.children(recursive=True)
    except psutil.Error:
        return 0.0, 0.0, 0
    total = main
    for c in children:
        try:
            total += c.memory_info().rss
        except psutil.Error:
            pass  # a worker that ended between the listing and the reading
    return float(total), float(main), 1 + len(children)


def watch(cmd: list[str], interval: float) -> dict:
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd)
    proc = psutil.Process(p.pid)
    samples: list[tuple[float, float, float, int]] = []
    while p.poll() is None:
        tot, main, n = tree_rss(proc)
        if n:
            samples.append((time.perf_counter() - t0, tot, main, n))
        time.sleep(interval)
    wall = time.perf_counter() - t0
    if not samples:
        return {"exit_code": p.returncode, "wall_s": wall, "samples": 0}

    def at(frac: float) -> tuple[float, float]:
        s = samples[min(len(samples) - 1, int(frac * (len(samples) - 1)))]
        return s[1] / MIB, s[2] / MIB

    def window(lo: float, hi: float) -> float:
        part = samples[int(lo * len(samples)):max(int(lo * len(samples)) + 1, int(hi * len(samples)))]
        return max(s[2] for s in part)

    quarter = max(1, len(samples) // 4)
    first = [s[2] for s in samples[:quarter]]
    last = [s[2] for s in samples[-quarter:]]
    return {
        "command": cmd, "exit_code": p.returncode, "wall_s": round(wall, 1), "samples": len(samples),
        "peak_tree_MiB": round(max(s[1] for s in samples) / MIB, 1),
        "peak_main_MiB": round(max(s[2] for s in samples) / MIB, 1),
        "max_processes": max(s[3] for s in samples),
        "tree_main_MiB_at": {f"{int(f * 100)}%": [round(x, 1) for x in at(f)] for f in (0.25, 0.5, 0.75, 1.0)},
        "main_growth_first_to_last_quarter_MiB": round((max(last) - max(first)) / MIB, 1),
        "main_growth_middle_MiB": round((window(0.6, 0.8) - window(0.1, 0.3)) / MIB, 1),
        "series_s_tree_main_MiB": [[round(t, 1), round(a / MIB, 1), round(b / MIB, 1)] for t, a, b, _ in samples],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--interval", type=float, default=0.5, help="sampling interval, s (default 0.5)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("cmd", nargs=argparse.REMAINDER, help="-- COMMAND ARGS...")
    a = ap.parse_args(argv)
    cmd = a.cmd[1:] if a.cmd[:1] == ["--"] else a.cmd
    if not cmd:
        ap.error("give the command after --")
    res = watch(cmd, a.interval)
    series = res.pop("series_s_tree_main_MiB", [])
    print(json.dumps(res, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(json.dumps({**res, "series_s_tree_main_MiB": series}) + "\n")
    return 0 if res["exit_code"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
