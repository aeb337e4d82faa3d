"""refine.sequence's blend with the network: where the two agree the network's joints, where the fit
exchanged a pair of legs the network's for both (the network's side check decides which leg is which)."""
import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.body.skeleton import LEG_CHAINS
from rgbddog.refine.sequence import blend_with_network, exchanged_legs


def test_a_fit_that_exchanges_the_front_legs_gives_them_back_to_the_network():
    dog = make_dog(preset("beagle"))
    rng = np.random.default_rng(0)
    net = np.repeat(dog.neutral_joints[None], 3, 0) + [0.0, 0.0, 2.0]
    fit = net + rng.normal(0, 0.02, net.shape)               # disagrees a little everywhere
    (fl, fr), (hl, hr) = LEG_CHAINS
    fit[1, fl], fit[1, fr] = net[1, fr] + 0.01, net[1, fl] + 0.01      # frame 1: the front legs exchanged
    swapped = exchanged_legs(fit, net)
    assert swapped.tolist() == [[False, False], [True, False], [False, False]]
    out = blend_with_network(fit, net, dog)
    assert np.allclose(out[1, fl + fr], net[1, fl + fr])              # the network's front legs
    assert np.allclose(out[1, hl + hr], blend_with_network(fit[1:2], net[1:2] + 0.0, dog)[0, hl + hr])
    assert not np.allclose(out[0, fl], net[0, fl])                   # elsewhere the per-joint blend
    nan = net.copy()
    nan[2] = np.nan                                                   # no network joints: the fit
    assert np.allclose(blend_with_network(fit, nan, dog)[2], fit[2])


def test_the_size_match_table_is_the_presets_bones(dogs):
    from rgbddog.body.params import PRESET_NAMES
    from rgbddog.refine.sequence import PRESET_BONE_TOTALS
    assert list(PRESET_BONE_TOTALS) == list(PRESET_NAMES)
    for name, dog in dogs.items():                 # the breeds the session builds anyway: a changed generator shows
        assert abs(PRESET_BONE_TOTALS[name] - dog.bone_lengths.sum()) < 1e-4, name
