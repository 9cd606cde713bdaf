"""The Docker image, for real: scripts/docker_check.sh builds it on a private engine, runs it,
waits for healthy, checks non-root / read-only code, fetches /app and drives one browser check;
then, with 3 browser sessions open, computes maps in them and 3 at once in a second process in the
container (also without run_batch's lock), and checks that numba's threading layer is thread-safe
(not workqueue, issue 12), that the server logged it once and still answers and passes a health
probe; and it removes everything it started (also on failure). Needs root; ~5 minutes."""
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.docker


@pytest.mark.skipif(os.geteuid() != 0 or os.environ.get("TWOMASS_SKIP_DOCKER") == "1",
                    reason="needs root for a private Docker engine (or TWOMASS_SKIP_DOCKER=1)")
def test_image_builds_runs_healthy_and_serves_the_app():
    out = subprocess.run(["bash", "scripts/docker_check.sh"], cwd=ROOT, capture_output=True,
                         text=True, timeout=1500)
    assert out.returncode == 0, (out.stdout + out.stderr)[-4000:]
    assert "health: healthy" in out.stdout
    assert "docker check passed" in out.stdout
    layer = re.search(r"numba threading layer in the container: (\S+)", out.stdout)
    assert layer and layer.group(1) in ("tbb", "omp"), out.stdout[-3000:]
    assert re.search(r"log: .*numba threading layer: (tbb|omp)$", out.stdout, re.M)
    assert "concurrent maps (lock removed)" in out.stdout and "health: healthy (probe exit 0)" \
        in out.stdout
    leftovers = [p for p in Path("/tmp").glob("twomass-docker.*")]
    assert not leftovers, leftovers
