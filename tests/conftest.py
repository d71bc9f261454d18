import pytest

from handfold.world import ClothWorld


@pytest.fixture(scope="session")
def world_factory():
    """Fresh worlds on demand (construction compiles nothing after the first import)."""
    return lambda seed=0, config=None: ClothWorld(config, seed=seed)
