"""Misuse probes: bad calls, bad scenarios and signals against the FMUs and the command line.

Each probe runs in its own child process (so that a crash or a hang ends only the probe) and
prints one row: what a hostile user or a careless host did, and what came back. Run it
against the current build, or against another checkout's code and FMUs to compare::

    python benchmarks/misuse_probes.py --fmus fmus
    PYTHONPATH=/path/to/old/src python benchmarks/misuse_probes.py --fmus /path/to/old/fmus
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}

_FMU_PRELUDE = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

def slave(name):
    path = f"{FMUS}/{name}.fmu"
    d = read_model_description(path)
    s = FMU2Slave(guid=d.guid, unzipDirectory=extract(path), modelIdentifier=name, instanceName=name)
    s.instantiate(loggingOn=False)  # fmpy's default
    s.refs = {v.name: v.valueReference for v in d.modelVariables}
    s.setupExperiment(startTime=0)
    s.enterInitializationMode()
    return s

def status(call):
    try:
        call()
        return 0
    except FMICallException as error:
        return error.status

def report(*statuses):
    print(" then ".join({0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}[s]
                        for s in statuses))
"""

FMU_PROBES = {
    "m_platform = -1 at initialization (logging off)": """
s = slave("StewartPlatform"); s.setReal([s.refs["m_platform"]], [-1.0])
report(status(s.exitInitializationMode))""",
    "NaN force, doStep (logging off)": """
s = slave("StewartPlatform"); s.exitInitializationMode(); s.setReal([s.refs["F1"]], [float("nan")])
report(status(lambda: s.doStep(0, 0.01)))""",
    "trajectory = 'square' (logging off)": """
s = slave("Trajectory"); s.setString([s.refs["trajectory"]], ["square"])
report(status(s.exitInitializationMode))""",
    "getReal of value reference 99999, then a step": """
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.getReal([99999])), status(lambda: s.doStep(0, 0.01)))""",
    "getString on a Real, then a step": """
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.getString([s.refs["x"]])), status(lambda: s.doStep(0, 0.01)))""",
    "setReal on a Boolean, then a step": """
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.setReal([s.refs["stroke_limit_is_error"]], [1.0])), status(lambda: s.doStep(0, 0.01)))""",
    "deserialize random bytes, then a step": """
import os
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.deSerializeFMUstate(os.urandom(200))), status(lambda: s.doStep(0, 0.01)))""",
    "deserialize 100 000 nested brackets, then a step": """
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.deSerializeFMUstate(b"[" * 100000)), status(lambda: s.doStep(0, 0.01)))""",
    "the NMPC's state set into the Trajectory FMU": """
n = slave("NMPC"); n.exitInitializationMode(); t = slave("Trajectory"); t.exitInitializationMode()
report(status(lambda: t.setFMUstate(t.deSerializeFMUstate(n.serializeFMUstate(n.getFMUstate())))))""",
    "fixed parameter x0 set after initialization": """
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.setReal([s.refs["x0"]], [0.1])))""",
    "doStep(0, 1e300) on the plant": """
s = slave("StewartPlatform"); s.exitInitializationMode()
report(status(lambda: s.doStep(0, 1e300)))""",
    "doStep(0, 1e300) on the PID": """
s = slave("PID"); s.exitInitializationMode()
report(status(lambda: s.doStep(0, 1e300)))""",
}


def _child(code: str, fmus: Path, timeout: float) -> str:
    program = _FMU_PRELUDE.replace("{FMUS}", str(fmus)) + textwrap.dedent(code)
    try:
        result = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"no answer within {timeout:g} s (hangs)"
    if result.returncode < 0:
        return f"the host crashed ({signal.Signals(-result.returncode).name})"
    lines = result.stdout.strip().splitlines()
    return lines[-1] if lines else f"exit {result.returncode}: {result.stderr.strip().splitlines()[-1][:80]}"


def _scenario(folder: Path, fmus: Path, name: str, old: str = "", new: str = "") -> Path:
    text = (Path(__file__).resolve().parents[1] / "scenarios" / name / "SystemStructure.ssd").read_text()
    text = text.replace("../../fmus", str(fmus.resolve()))
    if old:
        text = text.replace(old, new)
    target = folder / f"{name}_{len(list(folder.iterdir()))}"
    target.mkdir()
    (target / "SystemStructure.ssd").write_text(text)
    return target


def _cli(arguments: list[str], out: Path, interrupt_after: float | None = None) -> str:
    command = [sys.executable, "-m", "stewart_fmu.cli", *arguments, "--out", str(out)]
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if interrupt_after is not None:
        time.sleep(interrupt_after)
        child.send_signal(signal.SIGINT)
    try:
        _, error = child.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        child.kill()
        return "no answer within 300 s"
    code = child.returncode
    exit_text = f"crashed ({signal.Signals(-code).name})" if code < 0 else f"exit {code}"
    lines = [line for line in error.strip().splitlines() if line.strip()]
    kept = []
    results = out / "results.csv"
    if results.exists():
        kept.append(f"results.csv {len(results.read_text().splitlines()) - 1} rows")
    if (out / "metrics.json").exists():
        text = (out / "metrics.json").read_text()
        kept.append(
            "metrics.json" + (" with NaN" if "NaN" in text else "") + (" with failure" if "failure" in text else "")
        )
    last = lines[-1][:90] if lines else ""
    return f"{exit_text}; {', '.join(kept) or 'nothing kept'}; {len(lines)} stderr lines; last: `{last}`"


def cli_probes(fmus: Path, folder: Path) -> dict[str, str]:
    out = folder / "out"
    out.mkdir()
    runs = {
        "PID with kd = 1 (a leg leaves the stroke at 0.94 s)": (
            [
                "run",
                str(_scenario(folder, fmus, "circle_pid", '<ssv:Real value="25.0"', '<ssv:Real value="1.0"')),
                "--no-progress",
            ],
            None,
        ),
        "--stop-time inf": (["run", str(_scenario(folder, fmus, "circle_pid")), "--stop-time", "inf"], None),
        "a Boolean `true` bound to the Real kd": (
            [
                "run",
                str(_scenario(folder, fmus, "circle_pid", '<ssv:Real value="25.0"', '<ssv:Boolean value="true"')),
                "--stop-time",
                "0.5",
                "--no-progress",
            ],
            None,
        ),
        "run of 0.5 s (metrics after 1 s undefined)": (
            ["run", str(_scenario(folder, fmus, "circle_pid")), "--stop-time", "0.5", "--no-progress"],
            None,
        ),
        "SIGINT 4 s into an NMPC run": (["run", str(_scenario(folder, fmus, "circle_osc_nmpc"))], 4.0),
    }
    rows = {}
    for i, (what, (arguments, interrupt)) in enumerate(runs.items()):
        rows[what] = _cli(arguments, out / str(i), interrupt)
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=Path, default=Path("fmus"), help="folder of the built FMUs")
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds before an FMU probe counts as a hang")
    args = parser.parse_args()
    print("| probe | answer |")
    print("|---|---|")
    for what, code in FMU_PROBES.items():
        print(f"| {what} | {_child(code, args.fmus.resolve(), args.timeout)} |", flush=True)
    with tempfile.TemporaryDirectory() as folder:
        for what, answer in cli_probes(args.fmus, Path(folder)).items():
            print(f"| `stewart-fmu run`: {what} | {answer} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
