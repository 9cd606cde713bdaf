"""The Docker image, for real: scripts/docker_check.sh builds it on a private engine, runs it,
waits for healthy, checks non-root / read-only code, fetches /app and drives one browser check;
then, with 3 browser sessions open, computes maps in them and 3 at once in a second process in the
container (also without run_batch's lock), and checks that numba's threading layer is thread-safe
(not workqueue, issue 12), that the server logged it once and still answers and passes a health
probe. Then it brings up deploy/docker-compose.yml (two app containers + the nginx proxy, which
renders deploy/nginx.conf.template at start; stand-in nginx:stable from Debian's nginx) and opens
browser sessions through the proxy, each changing a slider until the page shows new data, until
both app containers have served one. It removes everything it started (also on failure). Needs
root; 5-7 minutes on 2 shared cores (benchmarks/RESULTS.md)."""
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
    # the compose stack: a key press round-tripped through the proxy, on both app containers
    assert "compose check passed" in out.stdout
    assert re.search(r"session \d+: a key press on 'Load inertia error' changed omega_L", out.stdout)
    served = re.search(r"websockets per app container: \[(\d+), (\d+)\]", out.stdout)
    assert served and all(int(n) > 0 for n in served.groups()), out.stdout[-3000:]
    leftovers = [p for p in Path("/tmp").glob("twomass-docker.*")]
    assert not leftovers, leftovers
