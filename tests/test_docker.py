"""The Docker image, for real: scripts/docker_check.sh builds it on a private engine, runs it,
waits for healthy, checks non-root / read-only code, fetches /app and drives one browser check,
and removes everything it started (also on failure). Needs root; ~5 minutes."""
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(os.geteuid() != 0 or os.environ.get("TWOMASS_SKIP_DOCKER") == "1",
                    reason="needs root for a private Docker engine (or TWOMASS_SKIP_DOCKER=1)")
def test_image_builds_runs_healthy_and_serves_the_app():
    out = subprocess.run(["bash", "scripts/docker_check.sh"], cwd=ROOT, capture_output=True,
                         text=True, timeout=1500)
    assert out.returncode == 0, (out.stdout + out.stderr)[-4000:]
    assert "health: healthy" in out.stdout
    assert "docker check passed" in out.stdout
    leftovers = [p for p in Path("/tmp").glob("twomass-docker.*")]
    assert not leftovers, leftovers
