"""`python -m chairs_gen.train diffusion|prior --config X.toml ...`: the entry point for torchrun
(`torchrun --nproc_per_node=2 -m chairs_gen.train diffusion --config training/diffusion.toml`).
The same arguments as `chairs-gen train`."""

import sys

from chairs_gen.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
