"""The link to the emulated target: QEMU's ``mps2-an386`` board running a PIL image, and its UART protocol.

UART0 is QEMU's stdio, a byte stream to this process: every Ts of simulated time
:func:`cwstab.simulate.closed_loop.simulate` hands the plant's measured roll (float32) to :class:`PilController`,
which writes it (after the period's IMU samples, for an IMU-estimator build) and reads back the command, the
instructions ``cwstab_step`` executed, the DAQP iterations and the counters (:class:`StepRecord`). The hello
word at boot names the build (variant, real size, state size, IMU channels, two-IMU cross check) and carries the
SysTick calibration from which ticks are converted to instructions (:mod:`cwstab.verify.pil`).
"""

from __future__ import annotations

import math
import shutil
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cwstab.errors import ExportError
from cwstab.verify.isolation_view import CEstimatorView, CIsolationView

QEMU = "qemu-system-arm"
QEMU_APT = ("qemu-system-arm",)
"""Debian package of the emulator."""
MACHINE = "mps2-an386"
ICOUNT_SHIFT = 10
CLOCK_HZ = 168e6
"""Clock of the µs estimate: a 168 MHz Cortex-M4F (e.g. an STM32F4), Hz."""
CPI = 1.25
"""Cycles per instruction of the µs estimate (assumed: single-issue M4F, FPU ops and most ALU ops
in one cycle, loads two, taken branches two to four; flash wait states ignored)."""
HELLO = 0x31535743  # "CWS1"


def ensure_qemu(*, install: bool = True) -> str:
    """Path of ``qemu-system-arm``; installed with apt-get (as root) when missing and ``install``."""
    found = shutil.which(QEMU)
    if found is None and install:
        # the cross compiler's installer knows apt; reuse it for the emulator's package
        import os

        if shutil.which("apt-get") and os.geteuid() == 0:
            env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
            for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", *QEMU_APT]):
                subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
            found = shutil.which(QEMU)
    if found is None:
        raise ExportError(f"{QEMU} not found: install it with `apt-get install {' '.join(QEMU_APT)}`")
    return found


@dataclass(frozen=True)
class StepRecord:
    """What the target reports for one step."""

    tau: float
    instructions: int
    iterations: int
    fallbacks: int
    rejected: int
    failures: int
    cap_hits: int
    stack_bytes: int
    fast_samples: int = 0
    """IMU samples fed (``cwstab_imu_sample``) before this step (IMU-estimator builds)."""
    fast_instructions_max: int = 0
    """Most instructions of one of those fast steps."""
    fast_instructions_total: int = 0
    """Instructions of those fast steps together."""
    iso_slots: int = 0
    """Two-IMU builds: the isolated IMU slots after this step (bit s)."""
    isolations: int = 0
    """Two-IMU builds: isolations since init."""
    recoveries: int = 0
    """Two-IMU builds: re-admissions since init."""


class PilController:
    """The cross-compiled controller running in QEMU, behind the Controller protocol.

    Parameters
    ----------
    elf : Path
        A PIL image (:func:`build_pil_image`).
    Ts : float
        The design's sample time, s.
    name : str
        Identifier.
    timeout_s : float
        Longest wait for one answer of the target, s.
    channels : tuple of str
        The IMU channels of an IMU-estimator build (its design's ``sensing.channel_names``): the closed loop
        hands the IMU block to :meth:`sense`, and each step first sends the period's samples.
    isolation : tuple of (int, int), optional
        The two IMUs (slot order) of a build with the cross-IMU check: the target reports it after each step,
        and :attr:`estimator` ``.isolation`` gives it to the closed loop as Python's.
    """

    def __init__(
        self,
        elf: Path,
        Ts: float,
        name: str,
        timeout_s: float = 30.0,
        channels: tuple[str, ...] = (),
        isolation: tuple[int, int] | None = None,
    ) -> None:
        self.elf = Path(elf)
        self.Ts = Ts
        self.name = name
        self.timeout_s = timeout_s
        self.channels = channels
        self._iso_imus = isolation
        self.estimator = None if isolation is None else CEstimatorView(CIsolationView(self._iso_now, isolation))
        """With two IMUs: ``estimator.isolation`` (``mask``, ``isolations``, ``recoveries``) from the target's
        answers, what :func:`cwstab.simulate.closed_loop.simulate` records."""
        self._rows: list[list[float]] = []
        self.records: list[StepRecord] = []
        self._proc: subprocess.Popen[bytes] | None = None
        self.constrained = False
        self.state_bytes = 0
        self.ticks_per_insn = 0.0
        self._t_empty = 0

    def _start(self) -> None:
        self.close()
        cmd = [ensure_qemu(install=False), "-M", MACHINE, "-display", "none", "-monitor", "none", "-nodefaults"]
        cmd += ["-serial", "stdio", "-icount", f"shift={ICOUNT_SHIFT},align=off,sleep=off", "-kernel", str(self.elf)]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        hello = struct.unpack("<8I", self._read(32))
        magic, variant, real, state, t_empty, t_cal, cal_insns, flag = hello
        if magic != HELLO:
            raise ExportError(f"{self.elf.name}: unexpected hello {magic:#x} from the target")
        if flag != 0:
            raise ExportError(f"{self.elf.name}: cwstab_init returned {flag - (1 << 32) if flag >> 31 else flag}")
        if real != 4:
            raise ExportError(f"{self.elf.name}: the PIL runs float32 builds (sizeof(cwstab_real_t) = {real})")
        if (variant >> 8) & 0xFF != len(self.channels):
            raise ExportError(
                f"{self.elf.name}: the target reads {(variant >> 8) & 0xFF} IMU channels, expected {len(self.channels)}"
            )
        if bool((variant >> 16) & 1) != (self._iso_imus is not None):
            raise ExportError(f"{self.elf.name}: the target's two-IMU cross check does not match the design's")
        self.constrained = bool(variant & 0xFF)
        self.state_bytes = int(state)
        self._t_empty = int(t_empty)
        self.ticks_per_insn = (t_cal - t_empty) / cal_insns

    def _iso_now(self) -> tuple[int, int, int]:
        r = self.records[-1] if self.records else None
        return (0, 0, 0) if r is None else (r.iso_slots, r.isolations, r.recoveries)

    def _read(self, n: int) -> bytes:
        assert self._proc is not None
        assert self._proc.stdout is not None
        data = b""
        while len(data) < n:
            chunk = self._proc.stdout.read(n - len(data))
            if not chunk:
                err = self._proc.stderr.read().decode(errors="replace") if self._proc.stderr else ""
                raise ExportError(f"{self.elf.name}: the target stopped answering ({err.strip()[-200:] or 'EOF'})")
            data += chunk
        return data

    def reset(self) -> None:
        """Boot the target afresh (cwstab_init on the processor)."""
        self.records = []
        self._rows = []
        self._start()

    def sense(self, block: object) -> None:
        """The IMU samples of the last period, ``(ratio, channels)``; sent with the next step (before the first
        step only the last row, the sample at t_0, as :class:`cwstab.verify.ctypes_controller.CompiledController`)."""
        if not self.channels:
            return
        b = np.asarray(block, dtype=float)
        if b.ndim == 2 and b.shape[1] == len(self.channels):
            self._rows = [list(map(float, r)) for r in (b[-1:] if not self.records else b)]

    def _insns(self, ticks: int) -> int:
        return round((ticks - self._t_empty) / self.ticks_per_insn)

    def step(self, y: float) -> float:
        """Send the period's IMU samples (if any) and the reading (float32); return the target's command (N·m)."""
        if self._proc is None:
            self._start()
        assert self._proc is not None
        assert self._proc.stdin is not None
        msg = b""
        if self.channels:
            rows, self._rows = self._rows, []
            with np.errstate(over="ignore", invalid="ignore"):
                msg = struct.pack("<I", len(rows)) + np.asarray(rows, dtype="<f4").reshape(-1).tobytes()
        self._proc.stdin.write(msg + struct.pack("<f", y))
        self._proc.stdin.flush()
        tau, ticks, iters, fb, rej, fail, caps, stack = struct.unpack("<f7I", self._read(32))
        fast = (0, 0, 0)
        if self.channels:
            q, fmax, fsum = struct.unpack("<3I", self._read(12))
            fast = (q, self._insns(fmax) if q else 0, round((fsum - q * self._t_empty) / self.ticks_per_insn))
        iso = struct.unpack("<3I", self._read(12)) if self._iso_imus is not None else (0, 0, 0)
        self.records.append(StepRecord(float(tau), self._insns(ticks), iters, fb, rej, fail, caps, stack, *fast, *iso))
        return float(tau)

    @property
    def tau_w_hat(self) -> float:
        """Not sent by the target: NaN."""
        return math.nan

    @property
    def qp_fallbacks(self) -> int:
        """QP fallbacks reported by the target."""
        return self.records[-1].fallbacks if self.records else 0

    @property
    def rejected_samples(self) -> int:
        """Rejected readings reported by the target."""
        return self.records[-1].rejected if self.records else 0

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures reported by the target."""
        return self.records[-1].failures if self.records else 0

    def close(self) -> None:
        """Stop QEMU."""
        if self._proc is not None:
            self._proc.kill()
            self._proc.wait()
            for s in (self._proc.stdin, self._proc.stdout, self._proc.stderr):
                if s is not None:
                    s.close()
            self._proc = None
