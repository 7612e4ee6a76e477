"""run/env, host side (tests/env_checks.sh): a checkout under /tmp works, host paths named on
the command line are the same inside or refused (PPF_ENV_BIND). These checks must run on the
host: inside run/env (where the suite runs) they skip, and .ci/run runs tests/env_checks.sh on
the host before the suite. On a host with pytest: python3 -m pytest --noconftest tests/test_env.py"""
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "tests" / "env_checks.sh"
CHECKS = ["tmp_checkout", "outside_path", "relative_escape", "bind", "allowed"]


def test_check_list_matches_script():
    out = subprocess.run(["bash", str(SCRIPT), "--list"], capture_output=True, text=True, check=True).stdout
    assert out.split() == CHECKS


@pytest.mark.skipif(bool(os.environ.get("PPF_ENV_INSIDE")),
                    reason="run/env checks run on the host (.ci/run runs tests/env_checks.sh before the suite); "
                           "this is inside run/env")
@pytest.mark.parametrize("check", CHECKS)
def test_env_check(check):
    p = subprocess.run(["bash", str(SCRIPT), check], capture_output=True, text=True, timeout=300)
    if p.returncode == 77:
        pytest.skip(p.stdout.strip().splitlines()[0])
    assert p.returncode == 0, p.stdout + p.stderr
