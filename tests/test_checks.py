"""The shared argument check: one message for every room's choice arguments."""
import pytest

from mono3d_plugins.checks import check_choice


def test_accepts_every_choice_of_a_tuple_or_dict():
    check_choice('mode', 'a', ('a', 'b'))
    check_choice('mode', 'b', dict(a=1, b=2), 'Owner')


def test_message_names_owner_argument_choices_and_value():
    with pytest.raises(ValueError) as err:
        check_choice('mode', 'c', ('a', 'b'), 'FeatureExpansion')
    assert str(err.value) == "FeatureExpansion: mode must be one of ('a', 'b'), got 'c'"
    with pytest.raises(ValueError) as err:
        check_choice('rotation', 'loose', dict(paper=1, official=2))
    assert str(err.value) == "rotation must be one of ('paper', 'official'), got 'loose'"


def test_rooms_raise_it_at_construction():
    from mono3d_plugins.imvoxelgnet import FeatureExpansion
    from mono3d_plugins.monovpr import A3DPMetric
    from mono3d_plugins.prt import MOTMetric
    with pytest.raises(ValueError, match=r"^FeatureExpansion: mode must be one of .*'cubic'$"):
        FeatureExpansion(8, mode='cubic')
    with pytest.raises(ValueError, match=r"^MOTMetric: similarity must be one of .*'x'$"):
        MOTMetric(similarity='x')
    with pytest.raises(ValueError, match=r"^A3DPMetric: mode must be one of .*'x'$"):
        A3DPMetric(mode='x')
