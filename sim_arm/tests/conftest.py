"""Shared fixtures of the sim_arm tests."""
import pytest

from rigcommon.config import load_rig


@pytest.fixture(scope="session")
def powercube7():
    return load_rig("powercube7")


@pytest.fixture(scope="session")
def vertical2():
    return load_rig("vertical2")
