#!/usr/bin/env python3
"""Bootstrap for the two Quickstart commands; needs only python3 >= 3.11 and the package index.

    python3 dev.py sitl [companion sitl args...] # a SITL mission through sim-bridge -> out/sitl/
    python3 dev.py test [pytest args...]         # the test suite
    python3 dev.py sim [companion sim args...]   # the in-process paper-lab Lissajous -> out/
    python3 dev.py robustness [pytest args...]   # issue #9's model-error flights on every seed
    python3 dev.py sweep [SPEC.toml] [companion sweep args...]  # a Monte Carlo sweep -> out/sweep/
    python3 dev.py fuzz [--n N] [target ...]     # the fuzz targets, 10^5 inputs each (tests/fuzz/run.py)
    python3 dev.py soak [--minutes M] [...]      # 1 h of SITL missions at 10x with random faults (slungload_tools.soak)

Creates .venv/ at the repo root if it is missing, (re)installs the project editable with its
test extra (``pip install -e .[test]``) and MAVProxy for the conformance tests (``MAVPROXY``,
without its dependencies: see below) when the venv is new, pyproject.toml or that pin changed
since the last install (a sha256 stamp in .venv/) or a console script is missing, then runs the command
from the repo root and exits with its exit code.  Progress lines go to stderr so that the
command's stdout (e.g. ``--json`` metrics) stays clean.

``sitl`` passes ``--trajectory lissajous --out out/sitl`` first, ``sim`` passes ``--profile
paper-lab --trajectory lissajous --baseline --out out``; extra arguments follow, so ``python3
dev.py sim --profile ideal --json`` overrides the profile.  ``sweep`` flies
``configs/sweeps/envelope.toml`` (200 cases on every core) unless the first argument is a spec.

MAVProxy is installed with ``--no-deps``: its declared dependencies include vtk (566 MB) and
opencv (290 MB) for map and camera modules the tests never load; what the tests use of it
(mavproxy.py with the link, mode, arm, param and cmdlong modules) needs only pymavlink and
pyserial, which the project depends on anyway.
"""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

MIN_PYTHON = (3, 11)
ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".slungload-install-stamp"
MAVPROXY = "MAVProxy==1.8.75"  # an independent MAVLink client for tests/sitl/test_mavlink_mavproxy.py
SIM_DEFAULTS = ["--profile", "paper-lab", "--trajectory", "lissajous", "--baseline", "--out", "out"]
SITL_DEFAULTS = ["--trajectory", "lissajous", "--out", "out/sitl"]
SWEEP_DEFAULT = "configs/sweeps/envelope.toml"
USAGE = "usage: python3 dev.py {sitl,test,sim,robustness,sweep,fuzz,soak} [args...]\n" \
        "  sitl  fly the whole mission through a sim-bridge process (companion sitl); args are passed on\n" \
        "  sim   run the in-process closed-loop flight (companion sim); args are passed on\n" \
        "  test  run the test suite (pytest); args are passed on\n" \
        "  robustness  the drag and model-error flights of tests/closed_loop/test_robustness.py on seeds 0-2\n" \
        "  sweep [SPEC.toml]  a Monte Carlo sweep (companion sweep; default " + SWEEP_DEFAULT + "); args are passed on\n" \
        "  fuzz  the fuzz targets of tests/fuzz/targets, 100000 inputs each unless --n N; args are passed on\n" \
        "  soak  1 h of SITL missions at 10x speed with random faults (python -m slungload_tools.soak); args are passed on\n"


def say(message):
    print("dev.py: " + message, file=sys.stderr, flush=True)


def venv_bin(name):
    folder = "Scripts" if os.name == "nt" else "bin"
    suffix = ".exe" if os.name == "nt" else ""
    return VENV / folder / (name + suffix)


def pyproject_hash():
    return hashlib.sha256((ROOT / "pyproject.toml").read_bytes() + MAVPROXY.encode()).hexdigest()


def ensure_venv():
    """Create .venv/ if needed; return True if it was created now."""
    if venv_bin("python").exists():
        return False
    if VENV.exists():
        sys.exit(f"dev.py: {VENV} exists but has no {venv_bin('python').relative_to(ROOT)}; "
                 "remove it and run again")
    say(f"creating virtual environment .venv/ (Python {sys.version.split()[0]})")
    rc = subprocess.call([sys.executable, "-m", "venv", str(VENV)])
    if rc != 0:
        sys.exit(f"dev.py: 'python3 -m venv .venv' failed (exit {rc}); on Debian/Ubuntu "
                 "install the python3-venv package")
    return True


def ensure_installed(new_venv):
    """pip install -e .[test] when the venv is new, pyproject.toml changed or scripts vanished."""
    digest = pyproject_hash()
    stamp = STAMP.read_text().strip() if STAMP.exists() else None
    missing = [s for s in ("companion", "sim-bridge") if not venv_bin(s).exists()]
    if new_venv:
        reason = "new venv"
    elif stamp is None:
        reason = "no install stamp"
    elif stamp != digest:
        reason = "pyproject.toml or the MAVProxy pin changed"
    elif missing:
        reason = "missing console script " + ", ".join(missing)
    else:
        return
    say(f"installing slungload-companion editable with [test] into .venv/ ({reason}); "
        "this takes a minute the first time")
    pip = [str(venv_bin("python")), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    for cmd in (pip + ["-e", ".[test]"], pip + ["--no-deps", MAVPROXY]):
        rc = subprocess.call(cmd, cwd=ROOT)
        if rc != 0:
            sys.exit(f"dev.py: pip install failed (exit {rc}): {' '.join(cmd)}")
    STAMP.write_text(digest + "\n")


def run(cmd):
    """Run cmd from the repo root and exit with its exit code."""
    shown = [str(Path(cmd[0]).relative_to(ROOT))] + cmd[1:]
    say("running: " + " ".join(shown))
    if os.name == "posix":  # replace this process: signals and the exit code pass straight through
        os.chdir(ROOT)
        os.execv(cmd[0], cmd)
    sys.exit(subprocess.call(cmd, cwd=ROOT))


def main(argv):
    if sys.version_info < MIN_PYTHON:
        sys.exit("dev.py: Python %d.%d+ is required, this is %s (%s)"
                 % (MIN_PYTHON + (sys.version.split()[0], sys.executable)))
    if not argv or argv[0] in ("-h", "--help"):
        sys.stderr.write(USAGE)
        sys.exit(0 if argv else 2)
    command, args = argv[0], argv[1:]
    if command not in ("sim", "sitl", "test", "robustness", "sweep", "fuzz", "soak"):
        sys.stderr.write(f"dev.py: unknown command {command!r}\n" + USAGE)
        sys.exit(2)
    ensure_installed(ensure_venv())
    if command == "sim":
        run([str(venv_bin("companion")), "sim"] + SIM_DEFAULTS + args)
    if command == "sitl":
        run([str(venv_bin("companion")), "sitl"] + SITL_DEFAULTS + args)
    if command == "sweep":
        spec = [] if args and args[0].endswith(".toml") else [SWEEP_DEFAULT]
        run([str(venv_bin("companion")), "sweep"] + spec + args)
    if command == "fuzz":
        run([str(venv_bin("python")), str(ROOT / "tests" / "fuzz" / "run.py")] + args)
    if command == "soak":
        run([str(venv_bin("python")), "-m", "slungload_tools.soak"] + args)
    if command == "robustness":  # CI flies the model errors on seed 0 only
        os.environ["ROBUSTNESS_SEEDS"] = "0,1,2"
        run([str(venv_bin("python")), "-m", "pytest", "-rP", "tests/closed_loop/test_robustness.py"] + args)
    run([str(venv_bin("python")), "-m", "pytest"] + args)


if __name__ == "__main__":
    main(sys.argv[1:])
