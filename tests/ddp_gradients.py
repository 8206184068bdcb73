"""Gradients of one global batch, computed by the training loop on however many processes run
this script (`torchrun --nproc_per_node=2 tests/ddp_gradients.py ...` or plain python); rank 0
writes them, with the batch norms' running statistics. Used by test_train.py to compare 2 processes with 1."""

import sys

import torch
from safetensors.torch import save_file

from chairs_gen.train.config import load_recipe
from chairs_gen.train.distributed import close_world, exit_skipping_teardown, init_world
from chairs_gen.train.loop import Trainer
from chairs_gen.train.tasks import build_task


def main(recipe_path: str, data: str, out: str, global_batch: int, encoder_norm: str) -> None:
    world = init_world("cpu")
    torch.set_num_threads(1)
    recipe = load_recipe(recipe_path, {"train.batch_size": global_batch // world.size, "model.encoder.norm": encoder_norm})
    torch.manual_seed(recipe.train.seed)
    trainer = Trainer(recipe, build_task(recipe, data), out, world, progress=False)
    batch, draws = trainer.global_batch_at(3)
    loss, _ = trainer.backward(batch, draws)
    if world.main:
        tensors = {name: p.grad.detach().clone() for name, p in trainer.model.named_parameters() if p.grad is not None}
        # Batch norm's running statistics must follow the global batch too (eval mode uses them).
        tensors.update({f"buffer.{name}": b.detach().clone() for name, b in trainer.model.named_buffers()
                        if "running" in name})
        save_file(tensors, out)
    close_world(world)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5])
    exit_skipping_teardown(0)  # the gradients are written; the teardown is torch's, not what this tests
