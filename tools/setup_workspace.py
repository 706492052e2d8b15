#!/usr/bin/env python3
"""Set up the dac-ros workspace on a machine without a ROS install.

Steps, each skipped when its inputs have not changed since it last succeeded:

1. ``venv``     create ``.venv`` with this Python (3.11 is required by the wheels);
2. ``packages`` install ``requirements/base.txt`` under ``requirements/constraints.txt``;
3. ``patch``    rewrite the build machine's Python paths baked into the ROS
                wheels' exported CMake files (``/opt/python/cp311-cp311/...``);
4. ``build``    ``colcon build --symlink-install`` of ``src/`` into ``install/``.

A failing step prints its name and the reason and exits non-zero. Run it as
``make setup`` (or ``python3 tools/setup_workspace.py``); ``--force`` redoes
every step.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VENV = ROOT / ".venv"
VENV_PYTHON = VENV / "bin" / "python"
REQUIREMENTS = ROOT / "requirements" / "base.txt"
CONSTRAINTS = ROOT / "requirements" / "constraints.txt"
STAMPS = VENV / "dac-ros-setup.json"
REQUIRED_PYTHON = (3, 11)
# Paths of the machine the ROS wheels were built on, hard-coded in their
# exported CMake targets; CMake's generate step rejects them as non-existent.
WHEEL_BUILD_PYTHON_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
WHEEL_BUILD_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


class StepFailed(Exception):
    """A set-up step failed; the message says why."""


def log(message: str) -> None:
    print(f"[setup] {message}", flush=True)


def run(cmd: list[str], step: str, env: dict[str, str] | None = None) -> None:
    """Run a command, streaming its output; raise StepFailed on a non-zero exit."""
    log(f"{step}: $ {' '.join(cmd)}")
    result = subprocess.run(cmd, cwd=ROOT, env=env)
    if result.returncode != 0:
        raise StepFailed(f"`{' '.join(cmd[:3])} ...` exited with status {result.returncode}")


def digest(paths: list[Path], extra: str = "") -> str:
    """SHA-256 over the relative names and contents of ``paths`` (sorted) and ``extra``."""
    h = hashlib.sha256(extra.encode())
    for path in sorted(paths):
        h.update(str(path.relative_to(ROOT)).encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def load_stamps() -> dict[str, str]:
    try:
        return json.loads(STAMPS.read_text())
    except (OSError, ValueError):
        return {}


def save_stamp(name: str, value: str) -> None:
    stamps = load_stamps()
    stamps[name] = value
    STAMPS.write_text(json.dumps(stamps, indent=2, sort_keys=True) + "\n")


def step_venv() -> bool:
    """Create the project's virtual environment. Returns True if work was done."""
    if sys.version_info[:2] != REQUIRED_PYTHON:
        raise StepFailed(
            f"Python {REQUIRED_PYTHON[0]}.{REQUIRED_PYTHON[1]} is required (the ROS 2 Jazzy wheels are cp311); "
            f"this is {sys.version.split()[0]} at {sys.executable}"
        )
    if VENV_PYTHON.exists():
        return False
    run([sys.executable, "-m", "venv", str(VENV)], "venv")
    return True


def step_packages(force: bool) -> bool:
    """Install the pinned requirements. Returns True if work was done."""
    # What `make setup` installs: base.txt, the files it includes, and the constraints.
    # (requirements/bench.txt, for benchmarks only, is installed by hand.)
    requirement_files = [REQUIREMENTS, CONSTRAINTS] + [REQUIREMENTS.parent / line.split(maxsplit=1)[1]
                                                      for line in REQUIREMENTS.read_text().splitlines()
                                                      if line.startswith("-r ")]
    want = digest(requirement_files)
    if not force and load_stamps().get("packages") == want:
        return False
    run([str(VENV_PYTHON), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
         "-r", str(REQUIREMENTS), "-c", str(CONSTRAINTS)], "packages")
    save_stamp("packages", want)
    return True


def venv_paths() -> tuple[str, str]:
    """This interpreter's include directory and the venv's numpy include directory."""
    code = "import sysconfig, numpy; print(sysconfig.get_paths()['include']); print(numpy.get_include())"
    out = subprocess.run([str(VENV_PYTHON), "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        raise StepFailed(f"cannot query the venv's include paths: {out.stderr.strip()}")
    python_include, numpy_include = out.stdout.split()
    return python_include, numpy_include


def step_patch() -> bool:
    """Rewrite the wheels' build-machine paths in the venv's CMake exports. Idempotent."""
    python_include, numpy_include = venv_paths()
    # Longest first: the numpy path does not contain the include path, but be explicit.
    replacements = [(WHEEL_BUILD_NUMPY_INCLUDE, numpy_include), (WHEEL_BUILD_PYTHON_INCLUDE, python_include)]
    patched = []
    for cmake_file in sorted((VENV / "share").glob("*/cmake/*.cmake")):
        text = cmake_file.read_text()
        if "/opt/python/cp311-cp311" not in text:
            continue
        for old, new in replacements:
            text = text.replace(old, new)
        if "/opt/python/cp311-cp311" in text:
            raise StepFailed(f"{cmake_file} holds a build-machine path this script does not know how to rewrite")
        cmake_file.write_text(text)
        patched.append(cmake_file.relative_to(VENV))
    for path in patched:
        log(f"patch: rewrote build-machine Python paths in .venv/{path}")
    return bool(patched)


def build_inputs() -> list[Path]:
    """Files whose change needs a colcon rebuild.

    With --symlink-install the Python sources are used in place, so edits to
    modules need no rebuild; manifests, setup files, interfaces and data do.
    """
    inputs = [ROOT / "colcon.meta"]
    for path in (ROOT / "src").rglob("*"):
        if not path.is_file() or "__pycache__" in path.parts or path.suffix == ".pyc":
            continue
        if path.suffix == ".py" and path.name != "setup.py":
            continue
        inputs.append(path)
    return inputs


def step_build(force: bool) -> bool:
    """colcon build the workspace against the venv. Returns True if work was done."""
    want = digest(build_inputs(), extra=load_stamps().get("packages", ""))
    if not force and load_stamps().get("build") == want and (ROOT / "install" / "setup.bash").exists():
        return False
    env = dict(os.environ)
    env["PATH"] = f"{VENV / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(VENV)
    env["CMAKE_PREFIX_PATH"] = str(VENV)
    env["AMENT_PREFIX_PATH"] = str(VENV)
    env.pop("PYTHONPATH", None)
    colcon = VENV / "bin" / "colcon"
    if not colcon.exists():
        raise StepFailed(f"{colcon} is missing: the packages step did not install colcon-common-extensions")
    # The build mode must never change between runs (a plain build dir breaks a
    # later --symlink-install build); colcon.meta holds the per-package settings.
    run([str(colcon), "--log-base", "log", "build", "--symlink-install",
         "--base-paths", "src", "--event-handlers", "console_cohesion-", "summary+",
         "--cmake-args", f"-DPython3_EXECUTABLE={VENV_PYTHON}"], "build", env=env)
    save_stamp("build", want)
    return True


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--force", action="store_true", help="redo every step even if nothing changed")
    args = parser.parse_args()
    if args.force and STAMPS.exists():
        STAMPS.unlink()
    started = time.monotonic()
    steps = [
        ("venv", step_venv),
        ("packages", lambda: step_packages(args.force)),
        ("patch", step_patch),
        ("build", lambda: step_build(args.force)),
    ]
    done = []
    for name, step in steps:
        t0 = time.monotonic()
        try:
            did_work = step()
        except StepFailed as error:
            log(f"FAILED at step '{name}': {error}")
            return 1
        except Exception as error:  # noqa: BLE001 - report any crash with the step's name
            log(f"FAILED at step '{name}': {type(error).__name__}: {error}")
            return 1
        status = f"done in {time.monotonic() - t0:.1f} s" if did_work else "up to date"
        log(f"{name}: {status}")
        if did_work:
            done.append(name)
    summary = ", ".join(done) if done else "nothing to do"
    log(f"workspace ready in {time.monotonic() - started:.1f} s ({summary}); "
        f"use it with: source tools/env.sh")
    return 0


if __name__ == "__main__":
    if shutil.which("cmake") is None:
        log("FAILED at step 'prerequisites': cmake is not on PATH (apt-get install cmake g++)")
        sys.exit(1)
    sys.exit(main())
