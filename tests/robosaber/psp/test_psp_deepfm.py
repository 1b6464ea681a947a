import itertools

import pytest
import torch

from robosaber.psp.deepfm import DeepFM, fm_pairwise


def test_fm_term_equals_brute_force_pairwise_sum():
    g = torch.Generator().manual_seed(0)
    emb = torch.randn(7, 4, 5, generator=g, dtype=torch.float64)
    brute = torch.zeros(7, dtype=torch.float64)
    for i, j in itertools.combinations(range(4), 2):
        brute += (emb[:, i] * emb[:, j]).sum(dim=1)
    torch.testing.assert_close(fm_pairwise(emb), brute)


def test_shapes_offsets_and_parts():
    torch.manual_seed(0)
    model = DeepFM([5, 3, 2], embed_dim=4, mlp_dims=(8, 8), dropout=0.5).eval()
    x = torch.tensor([[0, 0, 0], [4, 2, 1], [1, 1, 0]])
    out = model(x)
    assert out.shape == (3,)
    assert model.embedding.weight.shape == (10, 4)
    assert model.offsets.tolist() == [0, 5, 8]
    # field embeddings come from the shared table at the offset rows
    torch.testing.assert_close(model.field_embeddings(x)[1, 1], model.embedding.weight[5 + 2])
    # output = first order + FM + MLP
    idx = x + model.offsets
    emb = model.embedding(idx)
    expected = model.linear(idx).sum(dim=(1, 2)) + model.bias + fm_pairwise(emb) + model.mlp(emb.flatten(1)).squeeze(1)
    torch.testing.assert_close(out, expected)
    # the deep part has Linear -> BatchNorm -> ReLU -> Dropout per hidden layer, then Linear(1)
    kinds = [type(m).__name__ for m in model.mlp]
    assert kinds == ["Linear", "BatchNorm1d", "ReLU", "Dropout"] * 2 + ["Linear"]
    assert model.mlp[-1].out_features == 1


def test_wrong_index_shape_raises():
    model = DeepFM([5, 3])
    with pytest.raises(ValueError):
        model(torch.zeros(4, 3, dtype=torch.long))


def test_output_is_unbounded_regression():
    # no sigmoid: with a large bias the output leaves (0, 1)
    model = DeepFM([2, 2], embed_dim=2).eval()
    with torch.no_grad():
        model.bias.fill_(5.0)
    assert model(torch.tensor([[0, 1]])).item() > 1.0
