"""benchmarks/bench_load.py refuses unbounded or malformed flags with a usage error (exit 2),
before it starts any server."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


@pytest.mark.parametrize("args, message", [
    (["--think", "-1"], "argument --think: -1 is outside [0, 60]"),
    (["--think", "nan"], "argument --think: nan is outside [0, 60]"),
    (["--think", "soon"], "argument --think: 'soon' is not a number"),
    (["--ks", "1,abc"], "argument --ks: 'abc' is not an integer"),
    (["--ks", "0"], "argument --ks: 0 is outside [1, 200]"),
    (["--ks", "1,1000"], "argument --ks: 1000 is outside [1, 200]"),
    (["--changes", "2.5"], "argument --changes: '2.5' is not an integer"),
    (["--changes", "0"], "argument --changes: 0 is outside [1, 1000]"),
    (["--soak", "-3"], "argument --soak: -3 is outside [0, 100000]"),
])
def test_bad_flags_are_usage_errors(args, message):
    out = subprocess.run([sys.executable, "benchmarks/bench_load.py", *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_good_flags_parse_to_their_values():
    import bench_load

    assert bench_load._ks("1,10,30") == [1, 10, 30]
    assert bench_load._bounded(float, 0.0, 60.0)("2.5") == 2.5
    assert bench_load._bounded(int, 0, 100_000)("0") == 0
