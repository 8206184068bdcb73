"""p(interaction | object, articulation): the head learns each object's label frequencies and its
gradient stays out of the diffusion model (sampling from it: `test_sample.py`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tiny_data import write_tiny_dataset

from chairs_gen.data.prepared import MAX_JOINTS
from chairs_gen.models.denoiser import Condition
from chairs_gen.models.interaction_head import InteractionHead, systematic_draw

ROOT = Path(__file__).resolve().parents[1]


def conditions(tokens: torch.Tensor, labels: torch.Tensor, joint_values: torch.Tensor | None = None) -> Condition:
    batch = len(labels)
    values = torch.zeros(batch, MAX_JOINTS) if joint_values is None else joint_values
    return Condition(object_tokens=tokens, object_centres=torch.zeros(batch, tokens.shape[1], 3),
                     joint_values=values, joint_mask=torch.zeros(batch, MAX_JOINTS, dtype=torch.bool),
                     joint_types=torch.zeros(batch, MAX_JOINTS, dtype=torch.long), interaction=labels)


def test_the_head_learns_each_objects_label_frequencies_and_draws_from_them():
    # two objects: A affords labels 1 and 2 equally often, B only label 3 (the vocabulary's 4th
    # entry, 4, never occurs); cross-entropy is minimised by these conditional frequencies
    torch.manual_seed(0)
    object_a, object_b = torch.randn(6, 16), torch.randn(6, 16)
    head = InteractionHead(object_dim=16, max_joints=MAX_JOINTS, num_interactions=5, width=32)
    optimiser = torch.optim.Adam(head.parameters(), lr=1e-2)
    generator = torch.Generator().manual_seed(1)
    for _ in range(300):
        is_a = torch.rand(64, generator=generator) < 0.5
        labels = torch.where(is_a, 1 + torch.randint(0, 2, (64,), generator=generator), 3)
        tokens = torch.where(is_a[:, None, None], object_a, object_b)
        loss, metrics = head.loss(conditions(tokens, labels))
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        p_a, p_b = head(conditions(torch.stack([object_a, object_b]), torch.tensor([1, 3]))).softmax(-1)
    np.testing.assert_allclose(p_a.numpy(), [0.5, 0.5, 0.0, 0.0], atol=0.06)
    np.testing.assert_allclose(p_b.numpy(), [0.0, 0.0, 1.0, 0.0], atol=0.02)
    draws = head.draw(conditions(object_a.expand(4000, -1, -1), torch.ones(4000, dtype=torch.long)),
                      torch.Generator().manual_seed(2))
    counts = torch.bincount(draws, minlength=5)
    assert counts[0] == 0 and counts[3] < 40 and counts[4] < 40  # never "none"; B's label rare on A
    assert abs(int(counts[1]) - int(counts[2])) < 300  # about half each: binomial sd is 32 per label


def test_systematic_draws_hold_each_label_in_proportion_within_a_batch():
    # 32 candidates of one object with p(stand) = 0.08: independent draws leave it out 7 % of the
    # time; drawn together, every label appears floor(32 p) or ceil(32 p) times, in every batch
    p = torch.tensor([0.08, 0.5, 0.0, 0.42])
    for seed in range(200):
        counts = torch.bincount(systematic_draw(p.expand(32, -1), torch.Generator().manual_seed(seed)), minlength=4)
        assert counts.sum() == 32 and counts[2] == 0  # never a label of probability 0
        assert torch.all((counts >= torch.floor(32 * p)) & (counts <= torch.ceil(32 * p))), (seed, counts)
    independent = [torch.bincount(torch.multinomial(p, 32, replacement=True, generator=torch.Generator().manual_seed(s)),
                                  minlength=4) for s in range(200)]
    assert sum(int(c[0] == 0) for c in independent) > 3  # what the systematic draw prevents


def test_each_row_of_a_systematic_draw_keeps_its_own_distribution():
    # rows with different distributions: the row-wise marginal over seeds is each row's own p
    p = torch.tensor([[0.2, 0.8, 0.0], [0.0, 0.0, 1.0], [0.5, 0.25, 0.25]])
    draws = torch.stack([systematic_draw(p, torch.Generator().manual_seed(seed)) for seed in range(4000)])
    for row in range(3):
        frequency = torch.bincount(draws[:, row], minlength=3).float() / len(draws)
        np.testing.assert_allclose(frequency.numpy(), p[row].numpy(), atol=0.025)  # binomial sd <= 0.008


def test_the_head_reads_the_articulation_state():
    # one object whose label depends on its joint: open (0.8) -> label 2, closed (0.0) -> label 1
    torch.manual_seed(0)
    tokens = torch.randn(1, 6, 16)
    head = InteractionHead(object_dim=16, max_joints=MAX_JOINTS, num_interactions=3, width=32)
    optimiser = torch.optim.Adam(head.parameters(), lr=1e-2)
    for _ in range(200):
        is_open = torch.rand(64) < 0.5
        values = torch.zeros(64, MAX_JOINTS)
        values[:, 0] = is_open.float() * 0.8
        condition = conditions(tokens.expand(64, -1, -1), 1 + is_open.long(), values)
        condition = Condition({**condition, "joint_mask": torch.arange(MAX_JOINTS).expand(64, -1) < 1})
        loss, metrics = head.loss(condition)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert metrics["interaction_accuracy"] > 0.98


def test_unlabelled_rows_do_not_train_the_head():
    head = InteractionHead(object_dim=8, max_joints=MAX_JOINTS, num_interactions=3, width=8)
    tokens = torch.randn(4, 5, 8)
    loss, metrics = head.loss(conditions(tokens, torch.zeros(4, dtype=torch.long)))
    loss.backward()
    assert float(loss.detach()) == 0.0 and float(metrics["interaction_ce"]) == 0.0
    assert all(p.grad is not None and not p.grad.any() for p in head.parameters())  # in the graph, zero
    # a mixed batch: the labelled rows alone set the loss
    labels = torch.tensor([0, 2, 0, 1])
    mixed, _ = head.loss(conditions(tokens, labels))
    only, _ = head.loss(conditions(tokens[[1, 3]], labels[[1, 3]]))
    assert float(mixed.detach()) == pytest.approx(float(only.detach()), rel=1e-6) and float(mixed.detach()) > 0


def test_the_heads_gradient_reaches_neither_the_encoder_nor_the_denoiser(tmp_path):
    from chairs_gen.train.config import load_recipe
    from chairs_gen.train.tasks import DiffusionTask

    data = write_tiny_dataset(tmp_path / "data", per_object=8)
    task = DiffusionTask(load_recipe(ROOT / "training" / "smoke.toml"), data)
    model = task.model
    assert model.interaction_head is not None and model.interactions == ["none", "lean_back", "sit_upright"]
    batch = task.collate([task.train_set[i] for i in range(6)])
    draws = model.draws(6, torch.Generator().manual_seed(0))

    head = model.interaction_head
    names = [n for n, _ in model.named_parameters()]

    def gradients() -> dict[str, torch.Tensor]:
        model.zero_grad(set_to_none=True)
        model.eval()  # batch norm: the same normalisation in both passes
        loss, metrics = model(batch, draws)
        loss.backward()
        parameters = dict(model.named_parameters())
        return {n: (parameters[n].grad.clone() if n in parameters and parameters[n].grad is not None
                    else torch.zeros(1)) for n in names}

    total = gradients()
    model.interaction_head = None  # the same model, its loss the diffusion loss alone
    diffusion_only = gradients()
    model.interaction_head = head
    for name in total:
        if name.startswith("interaction_head."):
            assert not diffusion_only[name].any()
        else:
            torch.testing.assert_close(total[name], diffusion_only[name], rtol=0, atol=0, msg=name)
    assert any(total[n].abs().sum() > 0 for n in total if n.startswith("interaction_head."))
