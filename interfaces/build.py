"""Builds the interface packages of this folder (nav2_msgs, tf2_msgs) into a virtual environment.

The pip route only: PyPI has ROS 2 Jazzy's build tools as wheels (ament_cmake, rosidl) but no
nav2_msgs and no tf2_msgs. ``scripts/env.sh`` runs this with the venv's python on every use::

    .venv/bin/python interfaces/build.py            # the venv is sys.prefix

What it does, in order:

1. A package that a sourced ROS install already has (``share/<pkg>/package.xml`` under a prefix
   of ``AMENT_PREFIX_PATH`` other than the venv) is used as it is and not built.
2. Without a C and a C++ compiler (``$CC`` / ``$CXX``, else ``cc`` / ``c++``) or the Python
   headers (``Python.h`` in sysconfig's include directory) it says so in one line and stops
   with exit code 0: the planner runs without its Nav2 interface.
3. A package is up to date, and not rebuilt, when its installed definitions (the ``.msg``,
   ``.srv``, ``.action`` files under ``share/<pkg>/`` and ``package.xml``) are byte-identical to
   this folder's and ``share/<pkg>/.biastar-build`` records the same recipe (``BUILD_RECIPE``,
   the interpreter, ``requirements-interfaces.txt``, its ``CMakeLists.txt``). Nothing in it
   depends on the checkout's path, so worktrees sharing one venv agree (about 50 ms).
4. Otherwise: installs the pinned build tools (and CMake / Ninja from their wheels,
   ``requirements-buildtools.txt``, where they are not on PATH), points the include paths that
   the ROS wheels' exported CMake targets carry from the machine that built them
   (``/opt/python/cp311-cp311/include/python3.11``, numpy's include under it) at this venv's
   (editing those files inside the venv only), then configures, builds and installs each
   package with CMake into the venv (build trees under ``.venv/build/interfaces/``).
   Python code and the C type supports only; ``-DBIASTAR_INTERFACES_CPP=ON`` in
   ``BIASTAR_INTERFACES_CMAKE_ARGS`` adds the C++ ones.

Output of pip and of the build goes to ``.venv/interfaces-build.log``; it is shown (its tail)
only on failure. ``.venv/.interfaces-status`` holds one line, what the last run decided
(``built``, ``sourced ...``, ``skipped: <reason>``, ``failed: <reason>``): the tests and the
node quote it when the interfaces are missing. Runs are serialised by a lock in the venv, so
two checkouts sharing one venv do not build at once.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
#: The packages, in no particular order (neither depends on the other).
PACKAGES = ("nav2_msgs", "tf2_msgs")
REQUIREMENTS = REPO / "requirements-interfaces.txt"
BUILD_TOOLS = REPO / "requirements-buildtools.txt"
#: Bump when a change of this file changes what gets installed (part of the recipe).
BUILD_RECIPE = "1"
#: The interface definition files: what the up-to-date check compares, installed vs ours.
_DEFINITION_SUFFIXES = {".msg", ".srv", ".action"}
#: Oldest CMake on PATH that is used; an older one is replaced by the pinned wheel.
MIN_CMAKE = (3, 20)
#: The wheels' build machine (manylinux image): its include paths end up in exported targets.
_FOREIGN_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
_FOREIGN_NUMPY = re.compile(
    r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include")


def say(msg: str) -> None:
    print(f"[biastar] {msg}", file=sys.stderr, flush=True)


class BuildError(RuntimeError):
    """A step failed; the message names it, the log has the details."""


class Builder:
    def __init__(self, venv: Path) -> None:
        self.venv = venv
        self.python = venv / "bin" / "python"
        self.log_path = venv / "interfaces-build.log"
        self.status_path = venv / ".interfaces-status"
        self.build_root = venv / "build" / "interfaces"

    # ------------------------------------------------------------------ decisions
    def sourced_prefix(self, pkg: str) -> Path | None:
        """The prefix of a sourced ROS install (not this venv) that has ``pkg``, or None."""
        for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
            if not entry:
                continue
            prefix = Path(entry)
            try:
                if prefix.resolve() == self.venv.resolve():
                    continue
            except OSError:
                continue
            if (prefix / "share" / pkg / "package.xml").is_file():
                return prefix
        return None

    @staticmethod
    def missing_toolchain() -> str | None:
        """Why the C build cannot run here (one line), or None."""
        for var, default, what in (("CC", "cc", "C"), ("CXX", "c++", "C++")):
            exe = shlex.split(os.environ.get(var, default) or default)[0]
            if shutil.which(exe) is None:
                return f"no {what} compiler ({exe} not found; apt install build-essential)"
        include = Path(sysconfig.get_paths()["include"])
        if not (include / "Python.h").is_file():
            ver = f"{sys.version_info.major}.{sys.version_info.minor}"
            return (f"no Python headers ({include}/Python.h not found; "
                    f"apt install python{ver}-dev)")
        return None

    def recipe(self, pkg: str) -> str:
        """Digest of how ``pkg`` is built: BUILD_RECIPE, the interpreter, the pinned tools and
        its CMakeLists.txt. Nothing of the checkout's location: worktrees that share one venv
        must agree, or each would rebuild after the other."""
        h = hashlib.sha256()
        h.update(f"{BUILD_RECIPE} {os.path.realpath(sys.executable)} {sys.version}\n".encode())
        h.update(REQUIREMENTS.read_bytes() + b"\0")
        h.update((HERE / pkg / "CMakeLists.txt").read_bytes())
        return h.hexdigest()

    def marker(self, pkg: str) -> Path:
        """Where a build records its recipe (beside the installed package, outside the install
        manifest, so a rebuild of the same definitions by another checkout keeps it)."""
        return self.venv / "share" / pkg / ".biastar-build"

    def up_to_date(self, pkg: str) -> bool:
        """Installed, built by this recipe, and its installed definitions (``.msg``, ``.srv``,
        ``.action`` under share/<pkg>/, and package.xml) byte-identical to ours."""
        if not self.installed(pkg) or not self.marker(pkg).is_file():
            return False
        if self.marker(pkg).read_text().strip() != self.recipe(pkg):
            return False
        share = self.venv / "share" / pkg
        ours = {p.relative_to(HERE / pkg) for p in (HERE / pkg).rglob("*")
                if p.suffix in _DEFINITION_SUFFIXES}
        theirs = {p.relative_to(share) for p in share.rglob("*")
                  if p.suffix in _DEFINITION_SUFFIXES}
        return ours == theirs and all(
            (share / rel).read_bytes() == (HERE / pkg / rel).read_bytes()
            for rel in [*ours, Path("package.xml")])

    def installed(self, pkg: str) -> bool:
        site = Path(sysconfig.get_paths()["purelib"])
        return ((self.venv / "share" / pkg / "package.xml").is_file()
                and (site / pkg / "__init__.py").is_file())

    # ------------------------------------------------------------------ steps
    def run(self, cmd: list[str], env: dict[str, str] | None = None, what: str = "") -> None:
        with open(self.log_path, "a") as log:
            log.write(f"\n$ {shlex.join(cmd)}\n")
            log.flush()
            proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                  stdin=subprocess.DEVNULL)
        if proc.returncode != 0:
            raise BuildError(f"{what or cmd[0]} failed (exit {proc.returncode})")

    def pip_install(self, requirements: Path) -> None:
        self.run([str(self.python), "-m", "pip", "install", "--disable-pip-version-check",
                  "-r", str(requirements)], what=f"pip install -r {requirements.name}")

    def ensure_build_tools(self) -> None:
        """CMake and Ninja: the ones on PATH when recent enough, else the pinned wheels."""
        cmake = shutil.which("cmake")
        ok = False
        if cmake and shutil.which("ninja"):
            out = subprocess.run([cmake, "--version"], capture_output=True, text=True).stdout
            m = re.search(r"(\d+)\.(\d+)", out)
            ok = bool(m) and (int(m.group(1)), int(m.group(2))) >= MIN_CMAKE
        if not ok:
            self.pip_install(BUILD_TOOLS)

    def fix_exported_include_paths(self) -> int:
        """Points the wheels' exported include paths at this interpreter's; returns files
        changed. Only files under the venv's share/ are touched."""
        import numpy

        include = sysconfig.get_paths()["include"]
        numpy_include = numpy.get_include()
        changed = 0
        for path in (self.venv / "share").glob("*/cmake/*.cmake"):
            text = path.read_text()
            if "/opt/python/" not in text:
                continue
            new = _FOREIGN_NUMPY.sub(numpy_include, text)
            new = _FOREIGN_INCLUDE.sub(include, new)
            if new != text:
                path.write_text(new)
                changed += 1
        return changed

    def build_one(self, pkg: str, env: dict[str, str], jobs: int) -> None:
        """A fresh build tree; the install overwrites the previous one in place (the package
        stays importable meanwhile), then removes what only the previous one had."""
        build = self.build_root / pkg
        manifest = build / "install_manifest.txt"
        previous = set(manifest.read_text().splitlines()) if manifest.is_file() else set()
        shutil.rmtree(build, ignore_errors=True)
        extra = shlex.split(os.environ.get("BIASTAR_INTERFACES_CMAKE_ARGS", ""))
        self.run(["cmake", "-S", str(HERE / pkg), "-B", str(build), "-G", "Ninja",
                  f"-DCMAKE_INSTALL_PREFIX={self.venv}", f"-DCMAKE_PREFIX_PATH={self.venv}",
                  f"-DPython3_EXECUTABLE={self.python}", "-DBUILD_TESTING=OFF", *extra],
                 env, what=f"cmake configure of {pkg}")
        self.run(["cmake", "--build", str(build), "-j", str(jobs)], env,
                 what=f"cmake build of {pkg}")
        self.run(["cmake", "--install", str(build)], env, what=f"cmake install of {pkg}")
        for line in previous - set(manifest.read_text().splitlines()):
            path = Path(line)
            if line and self.venv in path.parents and (path.is_file() or path.is_symlink()):
                path.unlink()

    def build(self, packages: list[str]) -> None:
        self.pip_install(REQUIREMENTS)
        self.ensure_build_tools()
        self.fix_exported_include_paths()
        env = dict(os.environ)
        env["PATH"] = f"{self.venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
        prefixes = [str(self.venv)] + [p for p in env.get("AMENT_PREFIX_PATH", "").split(
            os.pathsep) if p and p != str(self.venv)]
        env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
        env["CMAKE_PREFIX_PATH"] = os.pathsep.join(prefixes)
        env.pop("PYTHONPATH", None)  # the generators must not see the checkout's modules
        # Both packages at once: most of a build is serial (CMake configure, one code generator
        # after the other), so two side by side fill the cores better than one after the other.
        jobs = os.cpu_count() or 1
        with ThreadPoolExecutor(max_workers=len(packages)) as pool:
            for fut in [pool.submit(self.build_one, pkg, env, jobs) for pkg in packages]:
                fut.result()

    # ------------------------------------------------------------------ driver
    def main(self) -> int:
        sourced = {pkg: self.sourced_prefix(pkg) for pkg in PACKAGES}
        wanted = [pkg for pkg in PACKAGES if sourced[pkg] is None]
        if not wanted:
            where = sorted({str(p) for p in sourced.values()})
            self.status_path.write_text(f"sourced {' '.join(where)}\n")
            return 0
        reason = self.missing_toolchain()
        if reason is not None:
            self.status_path.write_text(f"skipped: {reason}\n")
            say(f"Nav2 interfaces ({', '.join(wanted)}) not built: {reason}; the planner runs "
                "without its Nav2 interface")
            return 0
        self.venv.mkdir(parents=True, exist_ok=True)
        with open(self.venv / ".interfaces.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            stale = [pkg for pkg in wanted if not self.up_to_date(pkg)]
            if not stale:
                said = self.status_path.read_text() if self.status_path.is_file() else ""
                if said.strip() != "built":  # e.g. a run without a compiler came between
                    self.status_path.write_text("built\n")
                return 0
            say(f"building the Nav2 interfaces ({', '.join(stale)}) into {self.venv} "
                f"(about 20 s; log: {self.log_path})")
            self.log_path.write_text(f"interfaces/build.py {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
            t0 = time.monotonic()
            try:
                self.build(stale)
                missing = [pkg for pkg in stale if not self.installed(pkg)]
                if missing:
                    raise BuildError(f"{', '.join(missing)} not installed after the build")
            except BuildError as exc:
                self.status_path.write_text(f"failed: {exc} (log: {self.log_path})\n")
                with open(self.log_path) as log:
                    tail = log.readlines()[-60:]
                sys.stderr.write("".join(tail))
                say(f"building the Nav2 interfaces failed: {exc}; full log: {self.log_path}")
                return 1
            for pkg in stale:
                self.marker(pkg).write_text(self.recipe(pkg) + "\n")
            self.status_path.write_text("built\n")
            say(f"Nav2 interfaces built in {time.monotonic() - t0:.0f} s")
        return 0


if __name__ == "__main__":
    sys.exit(Builder(Path(sys.prefix).resolve()).main())
