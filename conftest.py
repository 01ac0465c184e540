"""Every test runs inside the private network namespace (tools/isolate)."""
import pytest

from rigcommon.netns import isolation_problem


def pytest_sessionstart(session):
    problem = isolation_problem()
    if problem:
        pytest.exit(f"pytest: {problem}; run the tests through tools/isolate "
                    "(`make test`, or `tools/isolate .venv/bin/python -m pytest ...`).", returncode=3)
