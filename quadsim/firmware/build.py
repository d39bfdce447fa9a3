"""The Crazyflie firmware's own controllers, compiled from a checkout and called through ctypes.

quadsim keeps no firmware source (the firmware is GPL-3): `build` compiles the files the PID
cascade, the Mellinger and the power distribution need (`SOURCES`) from a firmware tree given by
path, with quadsim's flat entry points (`shim.c`, beside this module) and a stub `autoconf.h` that
selects the platform (`PLATFORMS`; no CMSIS, no kbuild: these files need neither), into a shared
library cached under `cache_root()` by firmware commit, platform and shim. `Firmware` loads a fresh
copy of it: the firmware keeps its controllers' state in file-scope variables, and each copy of the
library has its own.

A tree is a firmware work tree (src/ at its top) or a git directory of one (e.g. a bare mirror): the
latter is exported with `git archive` first. The commit is `git rev-parse HEAD` of either.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SOURCES = (
    "src/modules/src/controller/controller_pid.c",
    "src/modules/src/controller/position_controller_pid.c",
    "src/modules/src/controller/attitude_pid_controller.c",
    "src/modules/src/controller/controller_mellinger.c",
    "src/utils/src/pid.c",
    "src/utils/src/filter.c",
    "src/utils/src/num.c",
    "src/modules/src/power_distribution_quadrotor.c",
)
"""The firmware's files compiled, relative to its top."""
INCLUDES = (
    "src/modules/interface", "src/modules/interface/controller", "src/modules/interface/kalman_core",
    "src/hal/interface", "src/utils/interface", "src/utils/interface/lighthouse", "src/config",
    "src/drivers/interface", "src/platform/interface",
)
"""Its include folders (those of bindings/setup.py, CMSIS's aside)."""
# The flags of bindings/setup.py (-DUNIT_TEST_MODE turns the log and parameter tables off)
CFLAGS = ("-O3", "-fno-strict-aliasing", "-Wno-address-of-packed-member", "-DUNIT_TEST_MODE", "-shared", "-fPIC")
PLATFORMS = {"cf2": "CONFIG_PLATFORM_CF2", "cf21bl": "CONFIG_PLATFORM_CF21BL"}
"""The platforms built: the firmware's Kconfig symbol of each (platform_defaults.h includes its defaults)."""
N_IN, N_OUT = 26, 9
CONTROLLERS = {"pid": 1, "mellinger": 2}
"""The controllers the library steps, by quadsim's name: the shim's id."""
SHIM = Path(__file__).with_name("shim.c")


def platform_of(vehicle_name: str) -> str:
    """The firmware platform of a catalogue vehicle: 'cf21bl' for the 2.1 Brushless, else 'cf2'."""
    return "cf21bl" if vehicle_name.startswith("cf21B") else "cf2"


def cache_root() -> Path:
    """Where built libraries are kept: $QUADSIM_FIRMWARE_CACHE, else ~/.cache/quadsim-firmware."""
    root = os.environ.get("QUADSIM_FIRMWARE_CACHE")
    return Path(root) if root else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "quadsim-firmware"


def _git(path: Path, *args: str) -> str:
    p = subprocess.run(["git", "-C", str(path), *args], capture_output=True, text=True, timeout=60)
    if p.returncode != 0:
        raise ValueError(f"firmware: {path} is not a firmware checkout git can read ({p.stderr.strip()[:200]})")
    return p.stdout.strip()


def firmware_commit(path: str | os.PathLike) -> str:
    """The commit (40 hex digits) of a firmware tree or git directory.

    Raises
    ------
    ValueError
        A path git cannot read, naming `firmware`.
    """
    return _git(Path(path), "rev-parse", "HEAD")


@dataclass(frozen=True)
class Build:
    """A built library: its path, the firmware commit and the platform."""

    path: Path
    commit: str
    platform: str


def build(firmware: str | os.PathLike, platform: str = "cf2", *, cache: str | os.PathLike | None = None) -> Build:
    """Compile the firmware's controllers and power distribution with quadsim's shim (gcc), or find
    them compiled already for this commit, platform and shim.

    Parameters
    ----------
    firmware : path
        A firmware work tree, or a git directory of one.
    platform : {'cf2', 'cf21bl'}
        The platform whose defaults are compiled in.
    cache : path or None
        Where built libraries are kept (None: `cache_root()`).

    Raises
    ------
    ValueError
        Naming `firmware` (not a readable checkout, a source missing, gcc failing) or `platform`.
    """
    if platform not in PLATFORMS:
        raise ValueError(f"platform: unknown {platform!r}; choose from {', '.join(PLATFORMS)}")
    src = Path(firmware)
    if not src.exists():
        raise ValueError(f"firmware: {src} does not exist")
    commit = firmware_commit(src)
    key = hashlib.sha256(SHIM.read_bytes() + " ".join(SOURCES + CFLAGS).encode()).hexdigest()[:12]
    out = Path(cache) if cache is not None else cache_root()
    lib = out / f"{commit[:12]}-{platform}-{key}" / "libquadsim_firmware.so"
    if lib.exists():
        return Build(lib, commit, platform)
    if shutil.which("gcc") is None:
        raise ValueError("firmware: building the firmware's controllers needs gcc on PATH")
    with tempfile.TemporaryDirectory(prefix="quadsim-fw-") as tmp:
        top = src
        if not (src / "src").is_dir():  # a git directory: export its tree
            tree = Path(tmp) / "tree"
            tree.mkdir()
            archive = subprocess.run(["git", "-C", str(src), "archive", "HEAD", "src"], capture_output=True,
                                     timeout=120)
            if archive.returncode != 0:
                raise ValueError(f"firmware: git archive failed in {src}: {archive.stderr.decode()[:200]}")
            subprocess.run(["tar", "x", "-C", str(tree)], input=archive.stdout, check=True, timeout=120)
            top = tree
        for f in SOURCES:
            if not (top / f).is_file():
                raise ValueError(f"firmware: {top / f} is missing: not a crazyflie-firmware tree of the layout "
                                 "quadsim knows")
        gen = Path(tmp) / "generated"
        gen.mkdir()
        stub = f"/* quadsim's stub of kbuild's autoconf.h */\n#define {PLATFORMS[platform]} 1\n"
        (gen / "autoconf.h").write_text(stub + "#define CONFIG_CONTROLLER_PID 1\n")
        lib.parent.mkdir(parents=True, exist_ok=True)
        part = lib.with_suffix(f".{os.getpid()}.part")
        cmd = ["gcc", *CFLAGS, f"-I{gen}", *(f"-I{top / d}" for d in INCLUDES), str(SHIM),
               *(str(top / f) for f in SOURCES), "-o", str(part), "-lm"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if p.returncode != 0:
            raise ValueError(f"firmware: gcc failed: {p.stderr.strip()[-400:]}")
        os.replace(part, lib)
    return Build(lib, commit, platform)


class Firmware:
    """One instance of the firmware's controller `controller` ('pid' or 'mellinger') from a built
    library: a fresh copy of it, so that its file-scope state starts as the firmware's at boot.

    `step(tick, inputs)` runs one 1 kHz stabilizer tick (the controller, powerDistribution,
    powerDistributionCap) for the 26 inputs of shim.c and returns its 9 outputs; `power(thrust,
    roll, pitch, yaw)` the power distribution and the cap alone (4 motor commands and the cap flag).
    """

    def __init__(self, built: Build, controller: str):
        if controller not in CONTROLLERS:
            raise ValueError(f"controller: the firmware library steps {', '.join(CONTROLLERS)}, not {controller!r}")
        self.controller = controller
        self._dir = tempfile.TemporaryDirectory(prefix="quadsim-fw-copy-")
        copy = Path(self._dir.name) / built.path.name
        shutil.copyfile(built.path, copy)
        self._lib = ctypes.CDLL(str(copy))
        dp = ctypes.POINTER(ctypes.c_double)
        self._lib.qs_step.argtypes = [ctypes.c_int, ctypes.c_uint, dp, dp]
        self._lib.qs_power.argtypes = [ctypes.c_double] * 4 + [dp]
        self._lib.qs_init(CONTROLLERS[controller])
        self._in = np.zeros(N_IN)
        self._out = np.zeros(N_OUT)
        self._pin = self._in.ctypes.data_as(dp)
        self._pout = self._out.ctypes.data_as(dp)
        self.built = built

    def step(self, tick: int, inputs) -> np.ndarray:
        """One tick: the 9 outputs (control_t thrust, roll, pitch, yaw; motors [PWM]; capped)."""
        self._in[:] = inputs
        self._lib.qs_step(CONTROLLERS[self.controller], int(tick), self._pin, self._pout)
        return self._out.copy()

    def power(self, thrust: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
        """The legacy power distribution and the cap: the 4 motor commands [PWM] and the cap flag."""
        out = np.zeros(5)
        self._lib.qs_power(float(thrust), float(roll), float(pitch), float(yaw),
                           out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        return out
