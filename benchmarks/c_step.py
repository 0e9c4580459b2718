"""The exported C step: ns per call on x86-64, and size, stack and instructions on a Cortex-M4F.

Run: ``python benchmarks/c_step.py [--repeat 7] [--forms TEXT]``. For the explicit, implicit and
disturbance-estimating forms of Example 2 (the pendulum, 100 Hz implicit, 1 kHz explicit; and
the delay-compensated implicit forms (D1)-(D2), (D1')-(D2') for one sample of computation
delay, run with that delay) and of the order-6 chain (examples/specs/chain6.toml):

* x86-64: the C (double and float) compiled with ``-O2``, called 2e5 times per repeat by a C
  loop on random inputs of the size the loop sees (log-uniform magnitudes in [1e-4, 1]); the
  median ns per call over the repeats (``clock_gettime``, monotonic);
* Cortex-M4F (float, ``-Os``, newlib-nano): text/data/bss of the controller object and of a
  minimal firmware (``arm-none-eabi-size``), the stack of the deepest call chain below the step
  (``-fstack-usage``), and the mean instructions per step in a 1000-step closed loop under QEMU
  (``-icount shift=0``; :mod:`robustpi.codegen.pil`, which also checks u against Python).

Writes ``benchmarks/results/c_step.json`` (with ``--forms``, only the rows whose label contains
TEXT are measured again; the others are kept from the file). A benchmark, not a test: no test
asserts these times.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import robustpi as rp
import robustpi.codegen as cg
from robustpi.codegen.pil import processor_in_the_loop
from robustpi.design import DesignSpec, design
from robustpi.paper.example2 import GAINS

HERE = Path(__file__).resolve().parent
TIMER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "{name}.h"

int main(int argc, char **argv)
{{
    const int calls = atoi(argv[1]), repeat = atoi(argv[2]), n = 1000;
    static {name}_real in[1000][{N}_NUM_INPUTS];
    {name}_real u[{N}_NUM_OUTPUTS];
    FILE *f = fopen(argv[3], "rb");
    int r, k;
    volatile {name}_real sink = 0;
    if (!f || fread(in, sizeof in, 1, f) != 1) return 1;
    fclose(f);
    for (r = 0; r < repeat; ++r) {{
        {name}_state s;
        struct timespec t0, t1;
        {name}_init(&s);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (k = 0; k < calls; ++k) {{
            {name}_step(&s, &{name}_default_params, in[k % n], u);
            sink += u[0];
        }}
        clock_gettime(CLOCK_MONOTONIC, &t1);
        printf("%.3f\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / calls);
    }}
    return 0;
}}
"""


def cases():
    """(label, discrete block, plant, initial state, reference) of each benchmarked form."""
    pend = rp.controllers.sliding_pi(GAINS, 1.0, rp.controllers.example_rho_l, form="example",
                                     reference=True)
    ref = rp.reference.sinusoid(1.0, 1.0, order=2)
    plant = rp.plants.pendulum_dc_motor()
    spec = DesignSpec.from_toml(HERE.parent / "examples" / "specs" / "chain6.toml")
    d6 = design(spec)
    x6 = d6.initial_state[:6]
    out = []
    for form, method, Ts in (("explicit", "explicit", 0.001), ("implicit", "implicit", 0.01),
                             ("estimating", "implicit", 0.01)):
        d = rp.digital.discretize(pend, Ts, method, b_hat=0.8, u_limits=20.0,
                                  estimate_disturbance=form == "estimating")
        out.append((f"Example 2, {form}", d, plant, [0.5, 0.0], ref))
    for form in ("implicit", "estimating"):
        d = rp.digital.discretize(pend, 0.01, "implicit", b_hat=0.8, u_limits=20.0,
                                  estimate_disturbance=form == "estimating", delay=1)
        out.append((f"Example 2, {form}, delay 1 compensated", d, plant, [0.5, 0.0], ref))
    for form, method, Ts in (("explicit", "explicit", 0.001), ("implicit", "implicit", 0.005),
                             ("estimating", "implicit", 0.005)):
        d = rp.digital.discretize(d6.controller, Ts, method, b_hat=1.0,
                                  estimate_disturbance=form == "estimating")
        out.append((f"order-6 chain, {form}", d, d6.plant, x6, None))
    return out


def x86_ns(d, real: str, repeat: int, work: Path) -> float:
    name = f"b_{real}"
    h, c = cg.export_c(d, work, name=name, real=real, overwrite=True)
    (work / "timer.c").write_text(TIMER.format(name=name, N=name.upper()))
    exe = work / f"timer_{real}"
    subprocess.run([shutil.which("gcc") or "cc", "-std=c99", "-O2", f"-I{work}", str(c),
                    str(work / "timer.c"), "-o", str(exe), "-lm"], check=True)
    rng = np.random.default_rng(0)
    x = rng.choice([-1.0, 1.0], (1000, d.ninputs)) * 10.0 ** rng.uniform(-4, 0,
                                                                         (1000, d.ninputs))
    x.astype(np.float64 if real == "double" else np.float32).tofile(work / "in.bin")
    out = subprocess.run([str(exe), "200000", str(repeat), str(work / "in.bin")], check=True,
                         capture_output=True, text=True).stdout.split()
    return float(np.median([float(v) for v in out]))


def tables(results: dict) -> None:
    """Print the table of a results file (benchmarks/tables.py puts it in the README)."""
    print(f"x86-64: ns per NAME_step call, -O2, median of {results['repeat']} repeats of 2e5 "
          f"calls; Cortex-M4F: float, -Os, newlib-nano, instructions per step under QEMU "
          f"(-icount shift=0) in a {results['steps']}-step closed loop, sizes in bytes "
          f"(text+data+bss), stack of the deepest chain below the step (libm not counted)")
    print("| form | x86-64 double | x86-64 float | M4 instructions/step | M4 controller object "
          "| M4 minimal firmware | M4 stack | PIL max abs du |\n|---|---|---|---|---|---|---|---|")
    for r in results["rows"]:
        ctl, fw = r["controller_object"], r["minimal_firmware"]
        print(f"| {r['form']} | {r['x86_ns_double']:.0f} ns | {r['x86_ns_float']:.0f} ns | "
              f"{r['m4_instructions']:.0f} | {ctl[0]}+{ctl[1]}+{ctl[2]} | "
              f"{fw[0]}+{fw[1]}+{fw[2]} | {r['m4_stack']} B | {r['pil_max_du']:.2g} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--forms", default=None, help="measure only the forms whose label contains "
                    "this text (the other rows are kept from the results file)")
    args = ap.parse_args()
    path = HERE / "results" / "c_step.json"
    kept = {}
    if args.forms is not None:
        old = json.loads(path.read_text())
        if (old["repeat"], old["steps"]) != (args.repeat, args.steps):
            raise SystemExit("--forms needs the --repeat and --steps of the results file")
        kept = {r["form"]: r for r in old["rows"]}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for label, d, plant, x0, ref in cases():
            if args.forms is not None and args.forms not in label:
                if label in kept:
                    rows.append(kept[label])
                continue
            pil = processor_in_the_loop(d, plant, x0, steps=args.steps, reference=ref,
                                        substeps=4, timeout=300)
            assert pil.ok, str(pil)
            rows.append({
                "form": label,
                "x86_ns_double": x86_ns(d, "double", args.repeat, work),
                "x86_ns_float": x86_ns(d, "float", args.repeat, work),
                "m4_instructions": pil.instructions_per_step,
                "controller_object": list(pil.sizes["controller object"]),
                "minimal_firmware": list(pil.sizes["minimal firmware"]),
                "pil_firmware": list(pil.sizes["PIL firmware"]),
                "m4_stack": pil.stack,
                "pil_max_du": float(np.max(pil.du)),
            })
            print(rows[-1])
    results = {"repeat": args.repeat, "steps": args.steps, "rows": rows}
    tables(results)
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written: {path}")


if __name__ == "__main__":
    main()
