"""Alpha codecs: exact round trips, bin geometry, and both losses train the angle."""
import math

import pytest
import torch

from mono3d_plugins.gac3d.rotation import AxisHeadingAlphaCoder, MultiBinAlphaCoder
from mono3d_plugins.geometry.angles import wrap_to_pi

ANGLES = torch.linspace(-math.pi, math.pi, 721)[:-1]


def _ideal_multibin(alpha):
    """The 8 channels a perfect multi-bin head outputs for alpha."""
    member = MultiBinAlphaCoder.bin_membership(alpha)
    chans = []
    for k, center in enumerate(MultiBinAlphaCoder.bin_centers):
        logit = torch.where(member[:, k], 5.0, -5.0)
        chans += [-logit / 2, logit / 2, torch.sin(alpha - center), torch.cos(alpha - center)]
    return torch.stack(chans, dim=-1)


def _ideal_axis_heading(alpha):
    axis, heading, offset = AxisHeadingAlphaCoder.encode(alpha)
    one = torch.nn.functional.one_hot
    return torch.cat([one(axis, 2) * 5.0, one(heading, 2) * 5.0,
                      torch.stack([torch.sin(offset), torch.cos(offset)], -1)], dim=-1)


def test_multibin_bins_cover_every_angle_and_overlap_by_60_degrees():
    member = MultiBinAlphaCoder.bin_membership(ANGLES)
    assert member.any(dim=1).all()
    both = member.all(dim=1).float().mean().item()
    assert both == pytest.approx(120 / 360, abs=0.01)  # two 60-degree overlaps


@pytest.mark.parametrize('coder,ideal', [(MultiBinAlphaCoder(), _ideal_multibin),
                                         (AxisHeadingAlphaCoder(), _ideal_axis_heading)])
def test_decode_inverts_ideal_outputs(coder, ideal):
    decoded = coder.decode(ideal(ANGLES))
    diff = wrap_to_pi(decoded - ANGLES)
    assert diff.abs().max() < 1e-5


def test_axis_heading_decomposition_is_exact():
    axis, heading, offset = AxisHeadingAlphaCoder.encode(ANGLES)
    assert offset.abs().max() <= math.pi / 4 + 1e-6
    rebuilt = AxisHeadingAlphaCoder.base_angle(axis, heading) + offset
    assert wrap_to_pi(rebuilt - ANGLES).abs().max() < 1e-6
    # hand cases: 0 -> (0, 0), pi -> (0, 1), pi/2 -> (1, 0), -pi/2 -> (1, 1)
    a, h, _ = AxisHeadingAlphaCoder.encode(torch.tensor([0.1, 3.0, 1.6, -1.6]))
    assert a.tolist() == [0, 0, 1, 1] and h.tolist() == [0, 1, 0, 1]


@pytest.mark.parametrize('coder', [MultiBinAlphaCoder(), AxisHeadingAlphaCoder()])
def test_loss_trains_free_outputs_to_the_angles(coder):
    torch.manual_seed(0)
    alpha = (torch.rand(64) * 2 - 1) * math.pi
    pred = torch.zeros(64, coder.channels, requires_grad=True)
    opt = torch.optim.Adam([pred], lr=0.05)
    first = None
    for _ in range(300):
        loss = coder.loss(pred, alpha)
        first = loss.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.1 * first
    err = wrap_to_pi(coder.decode(pred.detach()) - alpha).abs()
    assert err.max() < 0.05


@pytest.mark.parametrize('coder', [MultiBinAlphaCoder(), AxisHeadingAlphaCoder()])
def test_empty_loss_is_zero_with_graph(coder):
    pred = torch.zeros(0, coder.channels, requires_grad=True)
    loss = coder.loss(pred, torch.zeros(0))
    assert loss.item() == 0.0
    loss.backward()
