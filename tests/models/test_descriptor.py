"""The appearance descriptor: the original's parameter count, shapes, unit norm, classifier."""

import pytest
import torch

from strawpick.models.descriptor import (
    CosineSoftmax,
    Descriptor,
    DescriptorConfig,
    count_parameters,
)

torch.set_num_threads(1)


def test_parameter_count_matches_cosine_metric_learning():
    assert count_parameters(Descriptor()) == 2_800_864


def test_layer_by_layer_counts():
    net = Descriptor()
    assert count_parameters(net.stem) == (27 * 32 + 32) + (9 * 32 * 32 + 32)
    assert count_parameters(net.blocks[0]) == 2 * 9 * 32 * 32 + 32 + 32  # no pre-activation
    assert count_parameters(net.blocks[2]) == 32 + 9 * 32 * 64 + 64 + 9 * 64 * 64 + 64 + 32 * 64
    assert count_parameters(net.fc) + count_parameters(net.fc_norm) == 16 * 8 * 128 * 128 + 128


@pytest.mark.parametrize("hw", [(128, 64), (256, 128), (100, 50)])
def test_output_is_unit_norm_for_any_input_size(hw):
    net = Descriptor(DescriptorConfig(input_hw=hw)).eval()
    with torch.no_grad():
        f = net(torch.rand(2, 3, *hw))
    assert f.shape == (2, 128)
    torch.testing.assert_close(f.norm(dim=1), torch.ones(2))


def test_paper_input_size_scales_the_dense_layer():
    n = count_parameters(Descriptor(DescriptorConfig(input_hw=(256, 128))))
    assert n == 2_800_864 + (32 * 16 - 16 * 8) * 128 * 128


def test_cosine_softmax_logits():
    clf = CosineSoftmax(4, 3)
    with torch.no_grad():
        clf.weight.copy_(torch.tensor([[2.0, 0, 0, 0], [0, 3.0, 0, 0], [0, 0, 0, -1.0]]))
        clf.scale.fill_(1.0)
    f = torch.tensor([[1.0, 0, 0, 0]])
    kappa = torch.nn.functional.softplus(torch.tensor(1.0))
    torch.testing.assert_close(clf(f), kappa * torch.tensor([[1.0, 0.0, 0.0]]))
    torch.testing.assert_close(clf.penalty(), torch.tensor(0.05))
    assert count_parameters(clf) == 3 * 4 + 1


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="dropout"):
        DescriptorConfig(dropout=1.5)


def test_width_scales_every_stage_and_the_dense_layer():
    net = Descriptor(DescriptorConfig(input_hw=(32, 32), width=8))
    assert count_parameters(net.stem) == (27 * 8 + 8) + (9 * 8 * 8 + 8)
    assert count_parameters(net.blocks[4]) == 16 + 9 * 16 * 32 + 32 + 9 * 32 * 32 + 32 + 16 * 32
    # 32 -> 16 (pool) -> 8 -> 4: 4 x 4 cells of 32 channels
    assert count_parameters(net.fc) == 4 * 4 * 32 * 128
    with torch.no_grad():
        f = net.eval()(torch.rand(3, 3, 32, 32))
    assert f.shape == (3, 128)
    torch.testing.assert_close(f.norm(dim=1), torch.ones(3))


@pytest.mark.parametrize("kappa", [0.05, 0.6931471805599453, 10.0, 60.0])
def test_cosine_softmax_starts_at_kappa_init(kappa):
    clf = CosineSoftmax(4, 3, kappa_init=kappa)
    assert float(clf.kappa.detach()) == pytest.approx(kappa, rel=1e-5)


def test_cosine_softmax_default_start_is_the_original():
    assert float(CosineSoftmax(4, 3).scale.detach()) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="kappa_init"):
        CosineSoftmax(4, 3, kappa_init=0.0)


def test_relu_variant_has_the_same_parameters_and_unit_features():
    small = {"input_hw": (32, 32), "width": 8}
    elu = Descriptor(DescriptorConfig(**small))
    relu = Descriptor(DescriptorConfig(**small, activation="relu")).eval()
    assert count_parameters(relu) == count_parameters(elu)
    kinds = {type(m).__name__ for m in relu.modules()}
    assert "ReLU" in kinds and "ELU" not in kinds
    with torch.no_grad():
        f = relu(torch.rand(4, 3, 32, 32))
    torch.testing.assert_close(f.norm(dim=1), torch.ones(4))
    assert (f < 0).any()  # the dense layer's ELU: features are not clipped at zero
