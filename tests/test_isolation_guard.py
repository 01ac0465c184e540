"""Issue 2 item 8: every LCM/udp_multicast program refuses to start in a
namespace that has an interface besides loopback, with a message saying what
to do. The test builds such a namespace (a veth pair inside a nested private
namespace, so nothing can reach any real network) and starts programs in it."""
import os
import subprocess
import sys

import pytest

from rigcommon.config import REPO_ROOT
from rigcommon.netns import interfaces, isolation_problem


def in_namespace_with_veth(argv, env=None):
    script = ('ip link add rigtest0 type veth peer name rigtest1 && ip link set lo up && exec "$@"')
    return subprocess.run(["unshare", "-n", "--", "bash", "-c", script, "guard", *argv],
                          capture_output=True, text=True, env=env, timeout=30)


@pytest.fixture(scope="module", autouse=True)
def can_make_namespaces():
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.fail("cannot create a nested network namespace: " + probe.stderr.decode())


def test_this_suite_runs_isolated():
    assert interfaces() == ["lo"] and isolation_problem() is None


def test_cpp_program_refuses_outside_the_namespace():
    out = in_namespace_with_veth([str(REPO_ROOT / "build" / "common" / "cpp" / "lcm_smoke"), "publish-status", "1"])
    assert out.returncode == 3
    assert "refusing to open LCM/CAN multicast" in out.stderr and "rigtest" in out.stderr
    assert "tools/isolate" in out.stderr


def test_python_program_refuses_outside_the_namespace():
    code = "from rigcommon.netns import require_isolated; require_isolated('probe'); print('opened')"
    out = in_namespace_with_veth([sys.executable, "-c", code])
    assert out.returncode == 3 and "opened" not in out.stdout
    assert "probe: refusing to open LCM/CAN multicast" in out.stderr and "tools/isolate" in out.stderr


def test_pytest_itself_refuses_outside_the_namespace():
    out = in_namespace_with_veth([sys.executable, "-m", "pytest", "-q", "--co",
                                  str(REPO_ROOT / "common" / "tests" / "test_config.py")])
    assert out.returncode != 0 and "run the tests through tools/isolate" in (out.stdout + out.stderr)


def test_rig_netns_host_opts_out_on_purpose():
    env = dict(os.environ, RIG_NETNS="host")
    code = "from rigcommon.netns import require_isolated; require_isolated('probe'); print('opened')"
    out = in_namespace_with_veth([sys.executable, "-c", code], env=env)
    assert out.returncode == 0 and "opened" in out.stdout


def test_isolate_script_makes_a_loopback_only_namespace_from_a_non_isolated_one():
    out = in_namespace_with_veth([str(REPO_ROOT / "tools" / "isolate"), "cat", "/proc/self/net/dev"])
    assert out.returncode == 0, out.stderr
    names = [l.split(":")[0].strip() for l in out.stdout.splitlines()[2:]]
    assert names == ["lo"]
