import pytest

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset

# a spread of sizes and builds; built once for the whole run (~1 s each)
SAMPLE_BREEDS = ("chihuahua", "dachshund", "bulldog", "beagle", "german_shepherd", "great_dane")


@pytest.fixture(scope="session")
def dogs():
    return {name: make_dog(preset(name)) for name in SAMPLE_BREEDS}
