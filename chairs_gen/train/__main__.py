"""`python -m chairs_gen.train diffusion|prior --config X.toml ...`: the entry point for torchrun
(`torchrun --nproc_per_node=2 -m chairs_gen.train diffusion --config training/diffusion.toml`).
The same arguments as `chairs-gen train`."""

import os
import sys

from chairs_gen.cli import main

if __name__ == "__main__":
    code = main(["train", *sys.argv[1:]])
    # Leave without the interpreter's teardown: two gloo processes running the same Trainer
    # (tests/ddp_gradients.py) aborted there in 5 of 64 runs on the 2-core VM, after all their
    # work ("terminate called without an active exception", docs/results.md, 2026-12-24 10:07),
    # which torchrun reports as a failed run. By now the checkpoint is written (atomically) and the
    # process group destroyed; only the streams are left to flush.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)
