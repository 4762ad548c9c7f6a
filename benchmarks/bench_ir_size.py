"""How much code a first run compiles: the size of the optimized LLVM IR, a measure that
does not move with the machine's load.

Runs ``robotprint.simulate`` on the `assignment` preset with empty kernel caches and
counts the instructions of every compiled function's final LLVM module (its linked
callees included, as LLVM optimizes them there). Compile time follows this only roughly:
Numba's typing and lowering are not in it.

Run: python benchmarks/bench_ir_size.py [--scheme dopri5] [--baseline ../old/src]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

SCRIPT = """
import gc
import robotprint as rp
from numba.core.registry import CPUDispatcher
rp.simulate(rp.load_scenario("assignment", ["numerics.scheme={scheme}"]), threads=1)
functions = instructions = 0
for o in gc.get_objects():
    if isinstance(o, CPUDispatcher):
        for sig in o.signatures:
            text = o.overloads[sig].library.get_llvm_str()
            instructions += sum(1 for line in text.splitlines()
                                if line.startswith("  ") and not line.lstrip().startswith(";"))
            functions += 1
print(functions, instructions)
"""


def measure(source: str | None, scheme: str) -> tuple[int, int]:
    """Compiled functions and LLVM instructions of a cold run in a fresh interpreter."""
    with tempfile.TemporaryDirectory() as folder:
        env = dict(os.environ, ROBOTPRINT_CACHE_DIR=os.path.join(folder, "kernels"),
                   NUMBA_CACHE_DIR=os.path.join(folder, "numba"))
        if source is not None:
            env["PYTHONPATH"] = source
        out = subprocess.run([sys.executable, "-c", SCRIPT.format(scheme=scheme)], env=env,
                             check=True, capture_output=True, text=True).stdout.split()
    return int(out[-2]), int(out[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scheme", default="dopri5")
    parser.add_argument("--baseline", metavar="SRC", help="another checkout's src folder")
    args = parser.parse_args()
    versions = {"this": None} | ({"baseline": args.baseline} if args.baseline else {})
    for name, source in versions.items():
        functions, instructions = measure(source, args.scheme)
        print(f"{name:9s} {args.scheme}: {functions} functions, {instructions} LLVM "
              "instructions")


if __name__ == "__main__":
    main()
