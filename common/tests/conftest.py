import importlib.util

import pytest

from rigcommon.config import REPO_ROOT


@pytest.fixture(scope="session")
def vectors_tool():
    """tools/gen_kinematics_vectors.py as a module: its Eq. (1) transcription is
    the independent reference of the powercube7 tip."""
    path = REPO_ROOT / "tools" / "gen_kinematics_vectors.py"
    spec = importlib.util.spec_from_file_location("gen_kinematics_vectors", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
