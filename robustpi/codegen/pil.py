"""Processor in the loop: the exported float C on an emulated Cortex-M4, closed through a plant.

:func:`processor_in_the_loop` exports a discrete block with ``real="float"``, cross-compiles it
for a Cortex-M4 with hard float (``-mcpu=cortex-m4 -mthumb -mfloat-abi=hard
-mfpu=fpv4-sp-d16 -Os``, newlib-nano) together with a minimal firmware written here (vector
table, reset handler that copies .data, clears .bss and enables the FPU through CPACR, ARM
semihosting for I/O and exit), and runs it under QEMU::

    qemu-system-arm -M mps2-an386 -nographic -semihosting-config enable=on,target=native
                    -icount shift=0 -kernel fw.elf

The plant is simulated on the host (fixed-step RK4 with the target's u held over each sample
period, and applied ``discretization.delay``*Ts after its samples, as the engine applies a
computation delay: the previous u until then); at every sample the host sends the measured
inputs (as floats) through a FIFO, the target runs ``NAME_step`` and sends back its state
before the step, the status, u and the SysTick ticks the step took. After the run the host
evaluates the Python discrete block at exactly those inputs and states (in double) and
compares u: |du| must stay within

    tol_k = 8 * eps_float * (cond_k + U),   cond_k = sum_i |du/dv_i| * |v_i|,

v the inputs and the state of step k (the first-order effect of a relative perturbation
eps_float of each of them, i.e. the condition of the step; the derivatives by central
differences of the Python block) and U = max_k |u_k|, the scale of the terms that make up u
(rounding of a saturated proportional term has no derivative to show it).

With ``-icount shift=0`` QEMU's virtual clock advances 1 ns per instruction and the board's
25 MHz SysTick counts once per 40 instructions, so the mean ticks per step give the
instructions per step (to about one tick averaged over the run). Sizes come from
``arm-none-eabi-size`` (the controller object, the PIL firmware and a minimal firmware that only
calls the step), the stack from ``-fstack-usage`` and ``-fcallgraph-info`` (the deepest chain
below ``NAME_step``; the float libm functions it calls are not counted).
"""

from __future__ import annotations

import errno
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from .export import export_c

__all__ = ["processor_in_the_loop", "PILResult", "PILUnavailable", "toolchain", "ARM_FLAGS",
           "QEMU_COMMAND"]

ARM_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")
"""The Cortex-M4F target of the cross-compiler."""

QEMU_COMMAND = ("qemu-system-arm", "-M", "mps2-an386", "-nographic", "-semihosting-config",
                "enable=on,target=native", "-icount", "shift=0", "-kernel")
"""QEMU's command line, before the firmware's path."""

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion",
          "-Wfloat-conversion")

_SYSCLK = 25e6  # the mps2-an386 CPU clock that drives SysTick
_TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm")

_LINK = """MEMORY
{
  FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
  RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 4M
}
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS
{
  .text : { KEEP(*(.isr_vector)) *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
  end = .;
  _end = .;
}
"""

_STARTUP = r"""/* minimal Cortex-M4F startup (QEMU mps2-an386): vectors, reset, FPU, semihosting */
extern unsigned long _estack, _sidata, _sdata, _edata, _sbss, _ebss;
int main(void);
void Reset_Handler(void);
void Fault_Handler(void);

int semihost(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile ("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void semihost_exit(int code)
{
    int block[2] = { 0x20026, code };  /* ADP_Stopped_ApplicationExit, exit code */
    semihost(0x20, block);             /* SYS_EXIT_EXTENDED */
    for (;;) {}
}

void Fault_Handler(void) { semihost_exit(70); }

__attribute__((section(".isr_vector"), used))
const void *const vectors[16] = {
    &_estack, (const void *)Reset_Handler, (const void *)Fault_Handler,
    (const void *)Fault_Handler, (const void *)Fault_Handler, (const void *)Fault_Handler,
    (const void *)Fault_Handler, 0, 0, 0, 0, (const void *)Fault_Handler,
    (const void *)Fault_Handler, 0, (const void *)Fault_Handler, (const void *)Fault_Handler,
};

void Reset_Handler(void)
{
    unsigned long *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
    *(volatile unsigned long *)0xE000ED88 |= 0xFUL << 20;  /* CPACR: CP10, CP11 full access */
    __asm__ volatile ("dsb\n\tisb" ::: "memory");
    semihost_exit(main());
}
"""

_MAIN = r"""/* PIL loop: inputs from in.fifo; state before, status, u, SysTick ticks to out.fifo */
#include <string.h>
#include "{name}.h"

int semihost(int op, void *arg);
#define SYST_CSR (*(volatile unsigned long *)0xE000E010)
#define SYST_RVR (*(volatile unsigned long *)0xE000E014)
#define SYST_CVR (*(volatile unsigned long *)0xE000E018)

static int open_host(const char *path, int mode)
{{
    int args[3];
    args[0] = (int)path; args[1] = mode; args[2] = (int)strlen(path);
    return semihost(0x01, args);
}}

static int io(int op, int fd, void *buf, int len)
{{
    char *p = (char *)buf;
    while (len > 0) {{
        int args[3];
        int left;
        args[0] = fd; args[1] = (int)p; args[2] = len;
        left = semihost(op, args);  /* bytes not transferred */
        if (left < 0 || left > len) return -1;
        if (left == len && op == 0x06) return -1;  /* end of file */
        p += len - left;
        len = left;
    }}
    return 0;
}}

int main(void)
{{
    {name}_params p = {name}_default_params;
    {name}_state s;
    {name}_real in[{N}_NUM_INPUTS], u[{N}_NUM_OUTPUTS];
    int fin = open_host("in.fifo", 1), fout, steps, k, chk;
    if (fin < 0) return 2;
    fout = open_host("out.fifo", 5);
    if (fout < 0) return 3;
    if (io(0x06, fin, &steps, sizeof steps)) return 4;
    chk = {name}_check_params(&p);
    if (io(0x05, fout, &chk, sizeof chk)) return 5;
    {name}_init(&s);
    memset(u, 0, sizeof u);
    SYST_RVR = 0xFFFFFFUL;
    SYST_CVR = 0;
    SYST_CSR = 5UL;  /* enable, processor clock */
    for (k = 0; k < steps; ++k) {{
        unsigned long t0, t1, ticks;
        int status;
        if (io(0x06, fin, in, sizeof in)) return 6;
        if ({NX} > 0 && io(0x05, fout, &s, {NX} * (int)sizeof({name}_real))) return 7;
        t0 = SYST_CVR;
        status = {name}_step(&s, &p, in, u);
        t1 = SYST_CVR;
        ticks = (t0 - t1) & 0xFFFFFFUL;
        if (io(0x05, fout, &status, sizeof status) || io(0x05, fout, u, sizeof u)
            || io(0x05, fout, &ticks, sizeof ticks)) return 8;
    }}
    return 0;
}}
"""

_MINIMAL = r"""/* the smallest program that runs the controller: one step on volatile inputs */
#include "{name}.h"

volatile {name}_real inputs[{N}_NUM_INPUTS];
volatile {name}_real outputs[{N}_NUM_OUTPUTS];

int main(void)
{{
    {name}_state s;
    {name}_real in[{N}_NUM_INPUTS], u[{N}_NUM_OUTPUTS];
    int i, status;
    if ({name}_check_params(&{name}_default_params) != 0) return 1;
    {name}_init(&s);
    for (i = 0; i < {N}_NUM_INPUTS; ++i) in[i] = inputs[i];
    status = {name}_step(&s, &{name}_default_params, in, u);
    for (i = 0; i < {N}_NUM_OUTPUTS; ++i) outputs[i] = u[i];
    return status > 1;
}}
"""


class PILUnavailable(RuntimeError):
    """The cross-compiler or QEMU is not installed (``.ci/run`` installs them with apt)."""


def toolchain() -> dict[str, str]:
    """The paths of arm-none-eabi-gcc, arm-none-eabi-size and qemu-system-arm.

    Returns
    -------
    dict of str to str
        Tool name to path.

    Raises
    ------
    PILUnavailable
        Naming the tools that are missing and the apt packages that provide them.

    Examples
    --------
    >>> from robustpi.codegen.pil import toolchain, PILUnavailable
    >>> try:
    ...     sorted(toolchain())
    ... except PILUnavailable:
    ...     sorted(("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm"))
    ['arm-none-eabi-gcc', 'arm-none-eabi-size', 'qemu-system-arm']
    """
    found = {t: shutil.which(t) for t in _TOOLS}
    missing = [t for t, p in found.items() if p is None]
    if missing:
        raise PILUnavailable(
            f"processor in the loop needs {', '.join(missing)}: install the apt packages "
            f"gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
        )
    return {t: str(p) for t, p in found.items()}


@dataclass(frozen=True)
class PILResult:
    """What :func:`processor_in_the_loop` measured (module docstring).

    A record; the constructor stores its values as given.

    Parameters
    ----------
    name, method : str
        The C name and the discretisation method.
    Ts : float
        Sample period [s].
    t : ndarray (K,)
        Sample instants.
    u_target, u_python : ndarray (K, p)
        u of the emulated Cortex-M4 (float) and of the Python block (double) at the same
        inputs and state.
    du, tol : ndarray (K,)
        max |u_target - u_python| over the outputs, and the tolerance of each step.
    status : ndarray (K,)
        The step's return codes.
    sizes : dict
        ``{"controller object": (text, data, bss), "PIL firmware": ..., "minimal firmware":
        ...}`` in bytes (``arm-none-eabi-size``).
    stack : int
        Bytes of stack of the deepest call chain below NAME_step (libm not counted).
    instructions_per_step : float
        Mean instructions per NAME_step call (QEMU icount and SysTick).
    outputs : ndarray (K, n)
        The plant's outputs at the sample instants (the measured trajectory).
    delay : float, default 0
        The computation delay the host applied, in samples (``discretization.delay``).

    Raises
    ------
    TypeError
        When a field is missing.

    Examples
    --------
    >>> import numpy as np
    >>> r = PILResult("c", "implicit", 0.01, np.arange(2) * 0.01, np.zeros((2, 1)),
    ...               np.zeros((2, 1)), np.array([1e-7, 2e-7]), np.array([1e-5, 1e-5]),
    ...               np.zeros(2, dtype=int), {}, 128, 700.0, np.zeros((2, 2)))
    >>> r.ok, round(r.worst, 3)
    (True, 0.02)
    """

    name: str
    method: str
    Ts: float
    t: np.ndarray
    u_target: np.ndarray
    u_python: np.ndarray
    du: np.ndarray
    tol: np.ndarray
    status: np.ndarray
    sizes: dict[str, tuple[int, int, int]]
    stack: int
    instructions_per_step: float
    outputs: np.ndarray = field(repr=False)
    delay: float = 0.0

    @property
    def ok(self) -> bool:
        """Every step returned 0 and agreed with Python within its tolerance."""
        return bool(np.all(self.status == 0) and np.all(self.du <= self.tol))

    @property
    def worst(self) -> float:
        """max du/tol over the run (<= 1 passes)."""
        return float(np.max(self.du / self.tol))

    def __str__(self) -> str:
        delay = f", delay {self.delay:g} sample(s)" if self.delay else ""
        lines = [f"PIL {self.name}: {self.method} at Ts = {self.Ts:g} s{delay}, {self.t.size} "
                 f"steps on an emulated Cortex-M4F (QEMU mps2-an386): "
                 f"{'PASS' if self.ok else 'FAIL'}",
                 f"  max |du| = {np.max(self.du):.3g} (worst du/tol = {self.worst:.3g}); "
                 f"status != 0 in {int(np.sum(self.status != 0))} steps",
                 f"  instructions per step: {self.instructions_per_step:.0f}; stack "
                 f"{self.stack} B (deepest chain below the step, libm not counted)"]
        for what, (text, data, bss) in self.sizes.items():
            lines.append(f"  {what}: text {text} B, data {data} B, bss {bss} B")
        return "\n".join(lines)


def _run(cmd: list[str], cwd: Path, timeout: float) -> None:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    if res.returncode != 0:
        raise RuntimeError(f"{Path(cmd[0]).name} failed: {res.stderr.strip()[-2000:]}")


def _size(tool: str, path: Path) -> tuple[int, int, int]:
    out = subprocess.run([tool, str(path)], capture_output=True, text=True, check=True,
                         timeout=30).stdout.splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return text, data, bss


def _stack(ci: Path, root: str) -> int:
    """Deepest stack below ``root`` from a -fcallgraph-info=su file (acyclic by construction)."""
    text = ci.read_text()
    own: dict[str, int] = {}
    for title, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
        m = re.search(r"(\d+) bytes", label)
        own[title] = int(m.group(1)) if m else 0
    edges: dict[str, list[str]] = {}
    for a, b in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
        edges.setdefault(a, []).append(b)

    def depth(f: str, seen: tuple[str, ...]) -> int:
        if f in seen:
            raise RuntimeError(f"recursion in the generated C: {' -> '.join(seen + (f,))}")
        return own.get(f, 0) + max((depth(g, seen + (f,)) for g in edges.get(f, ())), default=0)

    return depth(root, ())


def _read_exact(fd: int, n: int, deadline: float, proc: subprocess.Popen) -> bytes:
    buf = b""
    while len(buf) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("the emulated controller did not answer in time")
        ready, _, _ = select.select([fd], [], [], min(left, 0.5))
        if not ready:
            if proc.poll() is not None:
                raise RuntimeError(f"QEMU exited with {proc.returncode} during the run")
            continue
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            if proc.poll() is not None:
                raise RuntimeError(f"QEMU exited with {proc.returncode} during the run")
            time.sleep(0.001)
        buf += chunk
    return buf


def _open_writer(path: Path, deadline: float, proc: subprocess.Popen) -> int:
    while True:
        try:
            fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError as err:
            if err.errno != errno.ENXIO:
                raise
            if proc.poll() is not None:
                raise RuntimeError(f"QEMU exited with {proc.returncode} before the run: "
                                   f"{proc.stderr.read().decode()[-500:] if proc.stderr else ''}"
                                   ) from None
            if time.monotonic() > deadline:
                raise TimeoutError("the emulated controller did not open its input") from None
            time.sleep(0.005)
            continue
        os.set_blocking(fd, True)
        return fd


def _signals(sys: ct.NonlinearIOSystem, t: float, x: Any, u: Any) -> dict[str, float]:
    y = np.asarray(sys.output(t, x, u), dtype=float).reshape(-1)
    return dict(zip(sys.output_labels, y, strict=True))


def processor_in_the_loop(
    discrete_ctrl: ct.NonlinearIOSystem,
    plant: ct.NonlinearIOSystem,
    initial_state: Any,
    *,
    steps: int = 1000,
    reference: ct.NonlinearIOSystem | None = None,
    substeps: int = 8,
    name: str = "pil_ctrl",
    workdir: str | Path | None = None,
    timeout: float = 60.0,
) -> PILResult:
    """Run the float C of ``discrete_ctrl`` on an emulated Cortex-M4F against ``plant``.

    Parameters
    ----------
    discrete_ctrl : control.NonlinearIOSystem
        A block from :func:`robustpi.digital.discretize` (any form
        :func:`robustpi.codegen.export_c` takes).
    plant : control.NonlinearIOSystem
        Continuous-time plant whose inputs are the controller's outputs (in order) and whose
        outputs (with the reference's) are the controller's inputs, by name.
    initial_state : array_like
        The plant's initial state.
    steps : int, default 1000
        Number of samples K.
    reference : control.NonlinearIOSystem, optional
        A block without inputs (:mod:`robustpi.reference`) whose outputs feed the
        controller's reference inputs.
    substeps : int, default 8
        RK4 steps of the plant per sample period.
    name : str, default "pil_ctrl"
        The C name.
    workdir : str or Path, optional
        Where the C, firmware and FIFOs go (a temporary folder by default, removed after).
    timeout : float, default 60
        Seconds for the whole run (compile, emulate); exceeded, QEMU is killed and the call
        raises TimeoutError.

    Returns
    -------
    PILResult

    Raises
    ------
    PILUnavailable
        If the cross-compiler or QEMU is missing.
    ValueError
        If a controller input is neither a plant nor a reference output, ``steps``,
        ``substeps`` or ``timeout`` is not positive, or the block cannot be exported.
    TimeoutError
        If the run exceeds ``timeout``.
    RuntimeError
        If compiling or the emulated run fails.

    Examples
    --------
    >>> import robustpi as rp
    >>> from robustpi.paper.example2 import GAINS
    >>> ctrl = rp.controllers.sliding_pi(GAINS, 1.0, rp.controllers.example_rho_l,
    ...                                  form="example")
    >>> d = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8)
    >>> try:
    ...     res = processor_in_the_loop(d, rp.plants.pendulum_dc_motor(), [0.5, 0.0],
    ...                                 steps=200)
    ...     ok = res.ok
    ... except PILUnavailable:
    ...     ok = True
    >>> ok
    True
    """
    tools = toolchain()
    for what, v in (("steps", steps), ("substeps", substeps)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"parameter '{what}' must be a positive integer, got {v!r}")
    if not (isinstance(timeout, (int, float)) and np.isfinite(timeout) and timeout > 0):
        raise ValueError(f"parameter 'timeout' must be a positive number of seconds, "
                         f"got {timeout!r}")
    d = getattr(discrete_ctrl, "discretization", None)
    if d is None:
        raise ValueError(f"parameter 'discrete_ctrl' must be a block from "
                         f"robustpi.digital.discretize, got {discrete_ctrl!r}")
    if not isinstance(plant, ct.NonlinearIOSystem) or plant.ninputs != discrete_ctrl.noutputs:
        raise ValueError(f"parameter 'plant' must be a NonlinearIOSystem with "
                         f"{discrete_ctrl.noutputs} input(s), got {plant!r}")
    x = np.asarray(initial_state, dtype=float).reshape(-1)
    if x.size != plant.nstates or not np.all(np.isfinite(x)):
        raise ValueError(f"parameter 'initial_state' must be {plant.nstates} finite values, "
                         f"got {initial_state!r}")
    known = set(plant.output_labels) | set(reference.output_labels if reference else ())
    missing = [s for s in discrete_ctrl.input_labels if s not in known]
    if missing:
        raise ValueError(f"parameter 'plant': the controller input(s) {missing} are neither "
                         f"plant nor reference outputs")
    deadline = time.monotonic() + float(timeout)
    own = workdir is None
    work = Path(tempfile.mkdtemp(prefix="robustpi-pil-")) if own else Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    try:
        return _pil(discrete_ctrl, plant, x, reference, int(steps), int(substeps), name, work,
                    tools, deadline)
    finally:
        if own:
            shutil.rmtree(work, ignore_errors=True)


def _build(dctrl: Any, name: str, work: Path, tools: Mapping[str, str],
           deadline: float) -> tuple[Path, dict[str, tuple[int, int, int]], int]:
    gcc, size = tools["arm-none-eabi-gcc"], tools["arm-none-eabi-size"]
    export_c(dctrl, work, name=name, real="float", overwrite=True)
    N, nx = name.upper(), dctrl.nstates
    (work / "startup.c").write_text(_STARTUP)
    (work / "pil_main.c").write_text(_MAIN.format(name=name, N=N, NX=nx))
    (work / "minimal.c").write_text(_MINIMAL.format(name=name, N=N))
    (work / "link.ld").write_text(_LINK)

    def left() -> float:
        return max(deadline - time.monotonic(), 1.0)

    arch = [*ARM_FLAGS, "-Os", "-ffunction-sections", "-fdata-sections"]
    _run([gcc, *arch, *STRICT, "-fstack-usage", "-fcallgraph-info=su", "-c", f"{name}.c", "-o",
          f"{name}.o"], work, left())
    for src in ("startup", "pil_main", "minimal"):
        _run([gcc, *arch, "-std=gnu99", "-Wall", "-Wextra", "-Werror", "-I.", "-c", f"{src}.c",
              "-o", f"{src}.o"], work, left())
    link = [*ARM_FLAGS, "-Os", "--specs=nano.specs", "--specs=nosys.specs", "-nostartfiles",
            "-Tlink.ld", "-Wl,--gc-sections"]
    for elf, objs in (("fw.elf", ["startup.o", "pil_main.o"]),
                      ("minimal.elf", ["startup.o", "minimal.o"])):
        _run([gcc, *link, *objs, f"{name}.o", "-lm", "-o", elf], work, left())
    sizes = {"controller object": _size(size, work / f"{name}.o"),
             "PIL firmware": _size(size, work / "fw.elf"),
             "minimal firmware": _size(size, work / "minimal.elf")}
    return work / "fw.elf", sizes, _stack(work / f"{name}.ci", f"{name}_step")


def _pil(dctrl: Any, plant: Any, x: np.ndarray, ref: Any, K: int, substeps: int, name: str,
         work: Path, tools: Mapping[str, str], deadline: float) -> PILResult:
    fw, sizes, stack = _build(dctrl, name, work, tools, deadline)
    Ts = float(dctrl.discretization.Ts)
    m, p, nx = dctrl.ninputs, dctrl.noutputs, dctrl.nstates
    for fifo in ("in.fifo", "out.fifo"):
        if (work / fifo).exists():
            (work / fifo).unlink()
        os.mkfifo(work / fifo)
    proc = subprocess.Popen([tools["qemu-system-arm"], *QEMU_COMMAND[1:], str(fw)], cwd=work,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    rfd = wfd = -1
    V = np.zeros((K, m), dtype=np.float32)
    X = np.zeros((K, nx), dtype=np.float32)
    U = np.zeros((K, p), dtype=np.float32)
    status = np.zeros(K, dtype=np.int32)
    ticks = np.zeros(K, dtype=np.uint32)
    Y = np.zeros((K, plant.noutputs))
    rec = np.dtype([("status", "<i4"), ("u", "<f4", (p,)), ("ticks", "<u4")])
    try:
        rfd = os.open(work / "out.fifo", os.O_RDONLY | os.O_NONBLOCK)
        wfd = _open_writer(work / "in.fifo", deadline, proc)
        os.write(wfd, np.int32(K).tobytes())
        chk = int(np.frombuffer(_read_exact(rfd, 4, deadline, proc), "<i4")[0])
        if chk != 0:
            raise RuntimeError(f"{name}_check_params refused the exported params (field {chk})")
        u = np.zeros(p)  # the u the plant sees (the actuator holds 0 before the first)
        delay = float(getattr(dctrl.discretization, "delay", 0.0))

        def rk4(t0: float, x: np.ndarray, u: np.ndarray, span: float, n: int) -> np.ndarray:
            h = span / n
            for j in range(n):  # RK4 with u held
                tj = t0 + j * h
                k1 = np.asarray(plant.dynamics(tj, x, u), dtype=float)
                k2 = np.asarray(plant.dynamics(tj + h / 2, x + h / 2 * k1, u), dtype=float)
                k3 = np.asarray(plant.dynamics(tj + h / 2, x + h / 2 * k2, u), dtype=float)
                k4 = np.asarray(plant.dynamics(tj + h, x + h * k3, u), dtype=float)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            return x

        for k in range(K):
            t = k * Ts
            sig = _signals(plant, t, x, u)
            Y[k] = list(sig.values())
            if ref is not None:
                sig |= _signals(ref, t, [], [])
            V[k] = [sig[s] for s in dctrl.input_labels]
            os.write(wfd, V[k].tobytes())
            if nx:
                X[k] = np.frombuffer(_read_exact(rfd, 4 * nx, deadline, proc), "<f4")
            r = np.frombuffer(_read_exact(rfd, rec.itemsize, deadline, proc), rec)[0]
            status[k], U[k], ticks[k] = r["status"], r["u"], r["ticks"]
            # the previous u until t + delay*Ts, then this one (the delay's split of the period)
            n_old = min(substeps, max(1, round(substeps * delay))) if delay else 0
            if n_old:
                x = rk4(t, x, u, delay * Ts, n_old)
            u = U[k].astype(float)
            if delay < 1:
                x = rk4(t + delay * Ts, x, u, (1 - delay) * Ts, max(1, substeps - n_old))
            if not np.all(np.isfinite(x)):
                raise RuntimeError(f"the plant's state became non-finite at t = {t + Ts:g} s")
        rc = proc.wait(timeout=max(deadline - time.monotonic(), 1.0))
        if rc != 0:
            raise RuntimeError(f"the firmware exited with {rc}")
    except subprocess.TimeoutExpired:
        raise TimeoutError("QEMU did not exit in time") from None
    finally:
        for fd in (rfd, wfd):
            if fd >= 0:
                os.close(fd)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()
    u_py, tol = _compare(dctrl, V.astype(float), X.astype(float))
    du = np.max(np.abs(U.astype(float) - u_py), axis=1)
    return PILResult(name=name, method=dctrl.discretization.method, Ts=Ts,
                     t=np.arange(K) * Ts, u_target=U.astype(float), u_python=u_py, du=du,
                     tol=tol, status=status, sizes=sizes, stack=stack,
                     instructions_per_step=float(np.mean(ticks)) * 1e9 / _SYSCLK,
                     outputs=Y, delay=delay)


def _compare(d: Any, V: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Python block's u at the target's inputs and states (K, p), and the tolerance (K,)."""

    def u_of(v: np.ndarray, xs: np.ndarray) -> np.ndarray:
        out = d.outfcn(0.0, xs.T if d.nstates else np.zeros((0, v.shape[0])), v.T, d.params)
        return np.asarray(out, dtype=float).reshape(d.noutputs, -1).T

    u = u_of(V, X)
    cond = np.zeros(V.shape[0])
    both = np.hstack([V, X])
    m = V.shape[1]
    for i in range(both.shape[1]):
        hstep = 1e-7 * np.maximum(np.abs(both[:, i]), 1e-6)
        up, dn = both.copy(), both.copy()
        up[:, i] += hstep
        dn[:, i] -= hstep
        diff = u_of(up[:, :m], up[:, m:]) - u_of(dn[:, :m], dn[:, m:])
        deriv = np.abs(diff) / (2 * hstep)[:, None]
        cond += np.max(deriv, axis=1) * np.abs(both[:, i])
    eps = float(np.finfo(np.float32).eps)
    return u, 8 * eps * (cond + np.max(np.abs(u)))
