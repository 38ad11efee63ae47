"""Run the elliptical vortex benchmark (Koumoutsakos 1997), uniform, AMR and AGM.

Physics: an inviscid elliptical vortex with semi-axes 0.8 and 1.6 (aspect ratio 2)
and peak vorticity 20, profile MMZ (omega = 20 (1 - f_q(r)), Melander, McWilliams &
Zabusky 1987) or quartic (omega = 20 (1 - r^4)). The MMZ vortex sheds filaments from
its tips and axisymmetrises (effective aspect ratio 2 -> 1.1 at t = 1.5, a local
maximum near 1.34 at t = 3.5-4, about 1.02 by t = 7); the quartic one stays
elliptical (about 1.42).

Scaling: lengths in the units of the semi-axes, time in units of 1/peak vorticity
times 20, so the eddy turnover time is 4 pi / 20 = 0.628; t = 8 is 12.7 turnovers.

Command (from the repository root)::

    .venv/bin/python demos/elliptical_vortex/run.py              # the default set
    .venv/bin/python demos/elliptical_vortex/run.py uniform-mp6-h0.01-t24   # t = 24
    .venv/bin/python demos/elliptical_vortex/report.py           # figures and tables

Each case (``cases.py``) becomes ``<root>/<case>`` (``--root``, default
runs/elliptical-vortex); a folder whose run already reached its end time is
skipped. Next to the run's own files it writes ``benchmark.json``: the case, the
two command lines, their elapsed time (compilation and outputs included) and the
load average before, during (every 15 s) and after each leg, and keeps the checkpoint at t = 1.5 as
``checkpoint-split.h5`` (the report's close-ups start from it).

Expected run time on 2 shared CPU cores: the default set about 35 minutes, of which
the finest run (h = 0.005, CFL 0.1, about 3-4 x 10^5 particles) about 8, the AMR
run to t = 1.5 about 6 and the AGM run to t = 1.5 (``agm-mp6-h0.025``) about 4; the
t = 24 run about 10 minutes. The cases run only when
named take longer: h = 0.005 at CFL 0.05 about 19 minutes, at CFL 0.025 about 37
(measured at a load average of 6), the AMR run to t = 8 about 13.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from cases import SPLIT_TIME, cases_of

DEFAULT_ROOT = Path("runs/elliptical-vortex")
SPLIT_CHECKPOINT = "checkpoint-split.h5"     # the checkpoint at SPLIT_TIME


def _leg(command: list, every: float = 15.0) -> dict:
    """Run one command line; return it with its elapsed time, the load averages
    around it and the 1-minute load sampled every ``every`` seconds while it ran."""
    before = os.getloadavg()
    started = time.perf_counter()
    samples = []
    with subprocess.Popen(command) as process:
        while True:
            try:
                process.wait(timeout=every)
                break
            except subprocess.TimeoutExpired:
                samples.append(os.getloadavg()[0])
    if process.returncode:
        raise subprocess.CalledProcessError(process.returncode, command)
    return {"command": " ".join(command[2:]).replace("taichi_mr", "taichi-mr", 1),
            "elapsed": time.perf_counter() - started,
            "load_before": before, "load_after": os.getloadavg(), "load_samples": samples}


def finished(folder: Path, end: float) -> bool:
    """Whether the run in ``folder`` reached ``end``."""
    summary = folder / "summary.json"
    if not summary.exists():
        return False
    data = json.loads(summary.read_text())
    return data["status"] == "finished" and data["time"] >= end * (1 - 1e-12)


def run_case(case, root: Path) -> Path:
    """Run ``case`` in two legs (to SPLIT_TIME, then on to its end) into root/case."""
    folder = root / case.name
    if finished(folder, case.end):
        print(f"{case.name}: done already ({folder})")
        return folder
    if folder.exists():
        raise SystemExit(f"{folder} holds an unfinished run; remove it first.")
    cli = [sys.executable, "-m", "taichi_mr"]
    legs = [_leg(cli + ["run", case.scene, *case.set_arguments(),
                        "--set", f"time.end={SPLIT_TIME}", "--set", "output.fields_every=0.5",
                        "--set", "output.diagnostics_every=2", "--quiet", "--out", str(folder)])]
    if case.end > SPLIT_TIME:
        # the state at SPLIT_TIME, kept for the report's close-ups (the resume leg
        # replaces checkpoint.h5)
        shutil.copyfile(folder / "checkpoint.h5", folder / SPLIT_CHECKPOINT)
        legs.append(_leg(cli + ["resume", str(folder / "checkpoint.h5"),
                                "--until", repr(case.end), "--quiet"]))
    record = {"case": case.name, "method": case.method, "scene": case.scene,
              "profile": case.profile, "overrides": case.overrides, "end": case.end,
              "reference": case.reference, "legs": legs}
    (folder / "benchmark.json").write_text(json.dumps(record, indent=2) + "\n")
    summary = json.loads((folder / "summary.json").read_text())
    print(f"{case.name}: t = {summary['time']:g}, {summary['steps']} steps, "
          f"{summary['wall_time']:.0f} s of stepping, load {legs[-1]['load_after'][0]:.2f}")
    return folder


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", help="case or method names (default: the default set)")
    parser.add_argument("--root", type=Path, default=DEFAULT_ROOT, help="folder of the run folders")
    args = parser.parse_args(argv)
    args.root.mkdir(parents=True, exist_ok=True)
    for case in cases_of(args.cases):
        run_case(case, args.root)


if __name__ == "__main__":
    main()
