"""SIL cost per slot: CPU milliseconds per lockstep slot of every process of a run (Linux).

    python bench/cpu_sil.py [--config configs/paper.yaml] [--seconds 8]

Starts a long lockstep run (``scc sil CONFIG --slots 100000`` into a temporary folder), waits
for its first slots, then reads every child process's CPU time (user + system, from
``/proc/PID/stat``) and the number of slots on record (``slots.jsonl``) at the start and at the
end of ``--seconds`` of the slot loop, and prints each process's CPU per slot and the rate.
CPU per slot depends much less on what else the machine runs than the rate does (a loaded
machine lengthens the waits, not the work).
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def children(root: int) -> dict[int, str]:
    """Every descendant of process ``root``: pid -> its ``-m`` module (and --uav)."""
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d))
    out, todo = {}, [root]
    while todo:
        for pid in kids.get(todo.pop(), []):
            todo.append(pid)
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ").split()
            except OSError:
                continue
            name = argv[argv.index("-m") + 1] if "-m" in argv else Path(argv[0]).name
            if "--uav" in argv:
                name += f" {argv[argv.index('--uav') + 1]}"
            out[pid] = name
    return out


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * TICK_S


def slots(out: Path) -> int:
    path = out / "slots.jsonl"
    return path.read_bytes().count(b"\n") if path.exists() else 0


def measure(config: str, seconds: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "scc.cli", "sil", config, "--slots", "100000", "--out", str(out)]
        run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 300
            while slots(out) < 20:
                if run.poll() is not None or time.monotonic() > deadline:
                    sys.exit(f"cpu_sil: the run ended or did not start (exit {run.poll()})")
                time.sleep(0.5)
            procs = children(run.pid)
            before, n0, t0 = {p: cpu_s(p) for p in procs}, slots(out), time.monotonic()
            time.sleep(seconds)
            after, n1, t1 = {p: cpu_s(p) for p in procs}, slots(out), time.monotonic()
        finally:
            run.send_signal(signal.SIGINT)
            run.wait(timeout=60)
    n = max(n1 - n0, 1)
    print(f"{config}: {n} slots in {t1 - t0:.1f} s = {n / (t1 - t0):.1f} slots/s, "
          f"load average {os.getloadavg()[0]:.1f}")
    total = 0.0
    for pid, name in sorted(procs.items(), key=lambda item: item[1]):
        ms = (after[pid] - before[pid]) / n * 1000
        total += ms
        print(f"  {name:24s} {ms:6.2f} ms CPU/slot")
    print(f"  {'total':24s} {total:6.2f} ms CPU/slot")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/paper.yaml")
    ap.add_argument("--seconds", type=float, default=8.0)
    a = ap.parse_args()
    measure(a.config, a.seconds)


if __name__ == "__main__":
    main()
