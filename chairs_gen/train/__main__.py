"""`python -m chairs_gen.train diffusion|prior --config X.toml ...`: the entry point for torchrun
(`torchrun --nproc_per_node=2 -m chairs_gen.train diffusion --config training/diffusion.toml`).
The same arguments as `chairs-gen train`."""

import sys

from chairs_gen.cli import main
from chairs_gen.train.distributed import exit_skipping_teardown

if __name__ == "__main__":
    # main() has written the checkpoint (atomically) and destroyed the process group by now
    exit_skipping_teardown(main(["train", *sys.argv[1:]]) or 0)
