"""The denoisers: shapes, masking, set conditions, classifier-free guidance, gradients, a tiny fit."""

from __future__ import annotations

import pytest
import torch

from chairs_gen.body.tokens import BodyTokenizer, TokenizerConfig
from chairs_gen.errors import ChairsGenError
from chairs_gen.models.denoiser import (
    Condition,
    DenoiserConfig,
    PoseDenoiser,
    SceneDiffuserConfig,
    SceneDiffuserDenoiser,
)
from chairs_gen.models.diffusion import (ClassifierFreeGuidance, PairedClassifierFreeGuidance, diffusion_loss,
                                        linear_schedule, paired_condition)

BATCH, OBJECTS, OBJECT_DIM, JOINTS, LABELS = 4, 16, 32, 12, 6


def tokenizer(layout: str = "per_joint", hands: bool = False) -> BodyTokenizer:
    return BodyTokenizer(TokenizerConfig(layout=layout, hands=hands))


def pose_model(tok: BodyTokenizer, **sizes) -> PoseDenoiser:
    sizes = {"width": 32, "depth": 2, "heads": 4, "object_dim": OBJECT_DIM, "num_interactions": LABELS, **sizes}
    return PoseDenoiser(DenoiserConfig.for_tokenizer(tok, **sizes))


def scene_model(tok: BodyTokenizer, **sizes) -> SceneDiffuserDenoiser:
    sizes = {"d_model": 32, "nblocks": 2, "heads": 2, "head_dim": 16, "norm_groups": 8,
             "object_dim": OBJECT_DIM, "num_interactions": LABELS, **sizes}
    return SceneDiffuserDenoiser(SceneDiffuserConfig.for_tokenizer(tok, **sizes))


MODELS = {"pose": pose_model, "scene": scene_model}


def make_condition(seed: int, batch: int = BATCH) -> Condition:
    g = torch.Generator().manual_seed(seed)
    n_joints = torch.tensor([0, 1, 3, 5])[torch.arange(batch) % 4]  # a rigid object included
    return Condition(
        object_tokens=torch.randn(batch, OBJECTS, OBJECT_DIM, generator=g),
        object_centres=torch.rand(batch, OBJECTS, 3, generator=g),
        joint_values=torch.randn(batch, JOINTS, generator=g),
        joint_mask=torch.arange(JOINTS)[None] < n_joints[:, None],
        joint_types=torch.randint(0, 4, (batch, JOINTS), generator=g),
        interaction=torch.randint(1, LABELS, (batch,), generator=g),
    )


def inputs(model, seed: int = 0, batch: int = BATCH):
    g = torch.Generator().manual_seed(seed)
    config = model.config
    x_t = torch.randn(batch, config.num_tokens, config.token_dim, generator=g)
    t = torch.randint(0, 100, (batch,), generator=g)
    return x_t, t


def replaced(condition: Condition, **fields) -> Condition:
    return Condition({**condition, **fields})


def ungated(model):
    """PoseDenoiser starts with zero adaLN modulations: every block is the identity and the
    condition has no effect yet. Give them small random values, as after some training."""
    if isinstance(model, PoseDenoiser):
        with torch.no_grad():
            for modulation in [block.modulation for block in model.blocks] + [model.final_modulation]:
                modulation[-1].weight.normal_(std=0.1)
                modulation[-1].bias.normal_(std=0.5)
    return model


@pytest.fixture(params=["pose", "scene"])
def model(request):
    torch.manual_seed(0)
    layout = "per_joint" if request.param == "pose" else "flat"  # each network's own layout
    return ungated(MODELS[request.param](tokenizer(layout))).eval()


# ------------------------------------------------------------------------------------ shapes, masks


@pytest.mark.parametrize("name", ["pose", "scene"])
@pytest.mark.parametrize("layout,hands", [("per_joint", False), ("per_joint", True), ("flat", False)])
def test_output_shape_and_padding(name, layout, hands):
    torch.manual_seed(0)
    tok = tokenizer(layout, hands)
    net = ungated(MODELS[name](tok)).eval()
    x_t, t = inputs(net)
    eps = net(x_t, t, make_condition(0))
    assert eps.shape == (BATCH, tok.num_tokens, tok.token_dim) == x_t.shape
    assert eps.dtype == torch.float32 and torch.isfinite(eps).all()
    padded = ~tok.valid
    assert (eps[:, padded] == 0).all()  # exactly zero at padded entries
    if padded.any():
        assert (eps[:, ~padded] != 0).any()
        # the noise in padded input entries is ignored
        noisy = torch.where(padded, torch.randn_like(x_t) * 10, x_t)
        assert torch.equal(net(noisy, t, make_condition(0)), eps)


def test_object_tokens_are_a_set(model):
    condition = make_condition(1)
    x_t, t = inputs(model)
    order = torch.randperm(OBJECTS, generator=torch.Generator().manual_seed(3))
    shuffled = replaced(condition, object_tokens=condition.object_tokens[:, order],
                        object_centres=condition.object_centres[:, order])
    eps = model(x_t, t, condition)
    torch.testing.assert_close(model(x_t, t, shuffled), eps, atol=1e-5, rtol=1e-5)
    rounding = (model(x_t, t, shuffled) - eps).abs().max()
    # tokens permuted without their centres are a different object (a small change at init:
    # the centre encoding starts with weights of 0.02)
    unpaired = replaced(condition, object_tokens=condition.object_tokens[:, order])
    change = (model(x_t, t, unpaired) - eps).abs().max()
    assert change > 1e-6 and change > 100 * rounding


def test_masked_joints_do_not_matter(model):
    condition = make_condition(2)
    x_t, t = inputs(model)
    eps = model(x_t, t, condition)
    absent = ~condition.joint_mask
    changed = replaced(condition, joint_values=torch.where(absent, 100.0, condition.joint_values),
                       joint_types=torch.where(absent, 3, condition.joint_types))
    assert torch.equal(model(x_t, t, changed), eps)
    # padded joints are masked out of the attention, not just zeroed: dropping their columns
    # (the most joints present is 5) changes nothing
    fewer = replaced(condition, **{k: condition[k][:, :5] for k in ("joint_values", "joint_mask", "joint_types")})
    torch.testing.assert_close(model(x_t, t, fewer), eps, atol=1e-6, rtol=1e-6)
    # ... while a present joint's value does (sample 3 has 5 joints)
    moved = condition.joint_values.clone()
    moved[3, 0] += 1.0
    differs = (model(x_t, t, replaced(condition, joint_values=moved)) - eps).abs().amax((1, 2))
    assert differs[3] > 1e-4 and (differs[:3] == 0).all()


def test_drop_condition_ignores_the_condition(model):
    x_t, t = inputs(model)
    a, b = make_condition(3), make_condition(4)
    assert torch.equal(model(x_t, t, a, drop_condition=True), model(x_t, t, b, drop_condition=True))
    assert (model(x_t, t, a, drop_condition=False) - model(x_t, t, b, drop_condition=False)).abs().amax((1, 2)).min() > 1e-4
    assert (model(x_t, t, a, drop_condition=True) - model(x_t, t, a)).abs().amax((1, 2)).min() > 1e-4


def test_batched_drop_condition_equals_per_sample_calls(model):
    x_t, t = inputs(model)
    condition = make_condition(5)
    drop = torch.tensor([True, False, False, True])
    mixed = model(x_t, t, condition, drop_condition=drop)
    dropped, kept = model(x_t, t, condition, drop_condition=True), model(x_t, t, condition, drop_condition=False)
    torch.testing.assert_close(mixed, torch.where(drop[:, None, None], dropped, kept), atol=1e-6, rtol=1e-6)
    for i in range(BATCH):  # and one sample at a time
        one = Condition({k: v[i:i + 1] for k, v in condition.items()})
        alone = model(x_t[i:i + 1], t[i:i + 1], one, drop_condition=bool(drop[i]))
        torch.testing.assert_close(alone, mixed[i:i + 1], atol=1e-5, rtol=1e-5)


def test_interaction_label(model):
    x_t, t = inputs(model)
    condition = make_condition(6)
    other = replaced(condition, interaction=torch.where(condition.interaction == 1, 2, 1))
    eps, eps_other = model(x_t, t, condition), model(x_t, t, other)
    assert (eps - eps_other).abs().amax((1, 2)).min() > 1e-4
    # dropping the label alone: as if the label were 0 ("none"), whatever it was
    open_ = torch.ones(BATCH, dtype=torch.bool)
    eps_open = model(x_t, t, replaced(condition, interaction_drop=open_))
    assert torch.equal(eps_open, model(x_t, t, replaced(other, interaction_drop=open_)))
    torch.testing.assert_close(eps_open, model(x_t, t, replaced(condition, interaction=torch.zeros(BATCH, dtype=torch.long))))
    assert (eps_open - eps).abs().amax((1, 2)).min() > 1e-4
    # per sample
    some = torch.tensor([True, False, True, False])
    partly = model(x_t, t, replaced(condition, interaction_drop=some))
    torch.testing.assert_close(partly, torch.where(some[:, None, None], eps_open, eps), atol=1e-6, rtol=1e-6)
    # under drop_condition the label is dropped too
    assert torch.equal(model(x_t, t, condition, drop_condition=True), model(x_t, t, other, drop_condition=True))


def test_classifier_free_guidance_batched_mode(model):
    x_t, t = inputs(model)
    condition = make_condition(7)
    calls = []

    def counted(x, t_, c, drop_condition=False):
        calls.append((x.shape[0], type(c)))
        return model(x, t_, c, drop_condition=drop_condition)

    batched = ClassifierFreeGuidance(counted, scale=3.0)(x_t, t, condition)
    assert calls == [(2 * BATCH, Condition)]  # one call of the doubled batch
    two_calls = ClassifierFreeGuidance(counted, scale=3.0, batch_calls=False)(x_t, t, condition)
    assert len(calls) == 3
    torch.testing.assert_close(batched, two_calls, atol=1e-5, rtol=1e-5)
    expected = 3.0 * model(x_t, t, condition) - 2.0 * model(x_t, t, condition, drop_condition=True)
    torch.testing.assert_close(batched, expected, atol=1e-5, rtol=1e-5)


# ------------------------------------------------------------------------------------ training


def dead_by_design(model, name: str) -> bool:
    """Self-attention over a single token: softmax is 1, so its query and key get no gradient."""
    return model.config.num_tokens == 1 and ("self_attention.query" in name or "attn1.query" in name)


@pytest.mark.parametrize("name,layout", [("pose", "per_joint"), ("pose", "flat"), ("scene", "flat"),
                                         ("scene", "per_joint")])
def test_gradients_reach_every_parameter(name, layout):
    torch.manual_seed(0)
    net = MODELS[name](tokenizer(layout)).train()
    schedule = linear_schedule()
    x0 = torch.randn(BATCH, net.config.num_tokens, net.config.token_dim)
    condition = replaced(make_condition(8), interaction_drop=torch.tensor([False, True, False, False]))

    def loss():
        g = torch.Generator().manual_seed(0)
        return diffusion_loss(net, schedule, x0, condition, generator=g, condition_dropout=0.5)

    # One step first: PoseDenoiser's adaLN gates start at zero, so its blocks get gradients
    # only once the gates have moved.
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3)
    loss().backward()
    assert all(p.grad is not None for p in net.parameters())
    optimiser.step()
    optimiser.zero_grad()
    loss().backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or not (p.grad != 0).any()]
    assert [n for n in dead if not dead_by_design(net, n)] == []
    if net.config.num_tokens == 1:
        # The query and the key half of the fused key/value projection get only rounding noise.
        attention = net.blocks[0].self_attention if name == "pose" else net.layers[1].blocks[0].attn1
        half = attention.key_value.weight.shape[0] // 2
        key, value = attention.key_value.weight.grad[:half], attention.key_value.weight.grad[half:]
        scale = value.abs().max()
        assert scale > 0 and key.abs().max() < 1e-6 * scale and attention.query.weight.grad.abs().max() < 1e-6 * scale


def test_pose_denoiser_fits_a_tiny_problem():
    torch.manual_seed(0)
    tok = tokenizer()
    net = pose_model(tok, width=64, depth=2, heads=4).train()
    schedule = linear_schedule()
    g = torch.Generator().manual_seed(1)
    x0 = torch.where(tok.valid, torch.randn(8, tok.num_tokens, tok.token_dim, generator=g), 0)
    condition = make_condition(9, batch=8)
    mask = tok.valid.expand_as(x0)
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(200):
        loss = diffusion_loss(net, schedule, x0, condition, generator=torch.Generator().manual_seed(0), mask=mask)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10, (losses[0], losses[-1])


# ------------------------------------------------------------------------------------ the contract


def test_condition_mapping_and_checks():
    condition = make_condition(10)
    assert set(condition) == {"object_tokens", "object_centres", "joint_values", "joint_mask", "joint_types",
                              "interaction"}
    rebuilt = Condition(dict(condition))
    assert all(torch.equal(rebuilt[k], condition[k]) for k in condition) and rebuilt.interaction_drop is None
    assert condition.to("cpu").batch_size == BATCH
    with pytest.raises(ChairsGenError, match="missing joint_mask"):
        Condition({k: v for k, v in condition.items() if k != "joint_mask"})
    with pytest.raises(ChairsGenError, match="unknown field"):
        Condition(condition, points=torch.zeros(BATCH, 3))
    with pytest.raises(ChairsGenError, match="object_centres"):
        replaced(condition, object_centres=torch.zeros(BATCH, OBJECTS + 1, 3))
    with pytest.raises(ChairsGenError, match="joint_mask must be bool"):
        replaced(condition, joint_mask=condition.joint_mask.float())
    net = pose_model(tokenizer())
    x_t, t = inputs(net)
    with pytest.raises(ChairsGenError, match="object_centres"):
        net(x_t, t, Condition({k: v for k, v in condition.items() if k != "object_centres"}))
    with pytest.raises(ChairsGenError, match="interaction indices"):
        net(x_t, t, replaced(condition, interaction=torch.full((BATCH,), LABELS)))
    with pytest.raises(ValueError, match="drop_condition"):
        net(x_t, t, condition, drop_condition=torch.tensor([True, False]))
    with pytest.raises(ValueError, match="batch"):
        net(x_t[:2], t[:2], condition)


def test_bf16_autocast():
    torch.manual_seed(0)
    net = pose_model(tokenizer()).eval()
    x_t, t = inputs(net)
    condition = make_condition(11)
    eps = net(x_t, t, condition)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        eps_bf16 = net(x_t, t, condition, drop_condition=torch.tensor([True, False, True, False]))
    assert eps_bf16.shape == eps.shape and torch.isfinite(eps_bf16).all()
    assert (eps_bf16[:, ~tokenizer().valid] == 0).all()


def test_scenediffuser_position_embedding_default():
    per_joint, flat = tokenizer("per_joint"), tokenizer("flat")
    layout = {"token_types": tuple(per_joint.token_types.tolist()),
              "token_widths": tuple(int(w) for w in per_joint.valid.sum(1))}
    assert SceneDiffuserConfig(**layout).use_position_embedding  # more than one token: on
    assert not SceneDiffuserConfig().use_position_embedding  # the flat token: off, as SceneDiffuser
    assert not SceneDiffuserConfig.for_tokenizer(flat).use_position_embedding
    assert not SceneDiffuserConfig(**layout, use_position_embedding=False).use_position_embedding


def test_object_extent_starts_as_the_identity_and_then_reads_the_bounding_box():
    torch.manual_seed(0)
    plain = ungated(pose_model(tokenizer())).eval()
    with_extent = pose_model(tokenizer(), use_object_extent=True).eval()
    missing, unexpected = with_extent.load_state_dict(plain.state_dict(), strict=False)
    assert unexpected == [] and sorted(missing) == ["extent_mlp.0.bias", "extent_mlp.0.weight",
                                                    "extent_mlp.2.bias", "extent_mlp.2.weight"]
    x_t, t = inputs(plain)
    condition = make_condition(3)
    with torch.no_grad():
        # its last Linear starts at zero: the output is the network's without it
        torch.testing.assert_close(with_extent(x_t, t, condition), plain(x_t, t, condition))
    with pytest.raises(ChairsGenError, match="object_centres"):
        with_extent(x_t, t, replaced(condition, object_centres=None))

    # without the centres' own encoding, the centres reach the network only through the box
    torch.manual_seed(1)
    boxed = ungated(pose_model(tokenizer(), use_object_extent=True, use_object_centres=False)).eval()
    with torch.no_grad():
        boxed.extent_mlp[-1].weight.normal_(std=0.5)
        boxed.extent_mlp[-1].bias.normal_(std=0.5)
        centres = condition.object_centres
        low, high = centres.amin(1, keepdim=True), centres.amax(1, keepdim=True)
        moved = low + (high - low) * torch.rand_like(centres)  # other points in the same box...
        moved[:, :2] = torch.cat([low, high], 1)  # ...which keeps its corners
        before = boxed(x_t, t, condition)
        torch.testing.assert_close(boxed(x_t, t, replaced(condition, object_centres=moved)), before)
        wider = replaced(condition, object_centres=centres * torch.tensor([1.0, 2.0, 1.0]))
        assert (boxed(x_t, t, wider) - before).abs().amax((1, 2)).min() > 1e-3
        # a dropped condition ignores the box as it ignores the object tokens
        drop = torch.ones(BATCH, dtype=torch.bool)
        torch.testing.assert_close(boxed(x_t, t, wider, drop_condition=drop), boxed(x_t, t, condition, drop_condition=drop))


@pytest.mark.parametrize("extent", [False, True])
def test_an_encoded_condition_gives_the_same_noise_at_every_step(extent):
    """A sampling run encodes its condition once (`PoseDenoiser.encode`); each step's prediction
    from it must be the one from the condition itself, the drop and the extent included."""
    torch.manual_seed(0)
    model = ungated(pose_model(tokenizer(), use_object_extent=extent)).eval()
    if extent:
        with torch.no_grad():
            model.extent_mlp[-1].weight.normal_(std=0.5)
    condition = make_condition(7)
    drop = torch.tensor([False, True, False, True])
    with torch.no_grad():
        encoded, encoded_dropped = model.encode(condition), model.encode(condition, drop)
        for seed in range(3):  # steps with other x_t and t read the same encoding
            x_t, t = inputs(model, seed)
            direct = model(x_t, t, condition)
            torch.testing.assert_close(model(x_t, t, encoded), direct, atol=0, rtol=0)
            torch.testing.assert_close(model(x_t, t, encoded_dropped), model(x_t, t, condition, drop_condition=drop),
                                       atol=0, rtol=0)
        assert (model(x_t, t, encoded_dropped) - direct).abs().amax((1, 2))[drop].min() > 1e-4
    with pytest.raises(ValueError, match="drop"):
        model(x_t, t, encoded, drop_condition=True)
    with pytest.raises(ValueError, match="batch"):
        model(x_t[:2], t[:2], encoded)


def test_classifier_free_guidance_on_a_condition_encoded_once_is_the_same_at_every_step():
    """With a cfg scale, `PoseDiffusion.sample` encodes the guidance's doubled batch once
    (`paired_condition`, the second half dropped) and mixes it by `PairedClassifierFreeGuidance`:
    each step must give what `ClassifierFreeGuidance` gives from the condition itself."""
    torch.manual_seed(0)
    model = ungated(pose_model(tokenizer())).eval()
    condition = make_condition(7)
    with torch.no_grad():
        paired = model.encode(*paired_condition(condition, BATCH))
        assert paired.batch_size == 2 * BATCH
        for seed in range(3):
            x_t, t = inputs(model, seed)
            per_step = ClassifierFreeGuidance(model, scale=3.0)(x_t, t, condition)
            torch.testing.assert_close(PairedClassifierFreeGuidance(model, scale=3.0)(x_t, t, paired), per_step,
                                       atol=0, rtol=0)
        assert (per_step - model(x_t, t, condition)).abs().amax() > 1e-4  # the guidance does mix
