"""twomass.robustness.robustness_map: axes, cells equal to independent simulate() runs, inputs."""
from __future__ import annotations

import math

import numpy as np
import pytest

import twomass.robustness as rob
from twomass import Scenario, simulate
from twomass import _kernel as K
from twomass.robustness import RobustnessMap, robustness_map
from twomass.simulate import METRIC_NAMES, check_steps, parameter_row


def assert_cell_equals_simulate(m: RobustnessMap, obs: str, i: int, j: int, base: Scenario):
    """Compare cell (i, j) with simulate() of a scenario built here, not by the map."""
    own = base.replace(observer=obs, inertia_ratio=float(m.inertia_ratio[j]),
                       **{m.error_axis: float(m.error[i])})
    assert m.scenario(obs, i, j) == own
    ref = simulate(own, n_points=m.n_points).metrics
    for name in METRIC_NAMES:
        got = m.metrics[obs][name][i, j]
        if name == "stable":
            assert bool(got) is ref[name], (obs, i, j, name)
        else:
            np.testing.assert_allclose(got, ref[name], rtol=1e-12, atol=1e-12,
                                       err_msg=f"{obs} cell ({i}, {j}) {name}")


def assert_no_nan(m: RobustnessMap):
    for obs in m.observers:
        for name, g in m.metrics[obs].items():
            if name != "stable":
                assert not np.isnan(g).any(), (obs, name)


# ------------------------------------------------------------------ axes, shapes
def test_axes_and_shapes():
    m = robustness_map(Scenario(), n_ratio=4, n_error=3, observers=("fast", "pi"))
    assert m.observers == ("fast", "pi")
    assert m.error_axis == "err_JL"
    assert m.inertia_ratio.shape == (4,) and m.error.shape == (3,)
    assert m.inertia_ratio[0] == 0.05 and m.inertia_ratio[-1] == 20.0
    np.testing.assert_allclose(np.diff(np.log(m.inertia_ratio)), math.log(400.0) / 3, rtol=1e-12)
    assert m.error.tolist() == [-0.5, 0.0, 0.5]
    assert m.shape == (3, 4)
    assert m.valid.shape == (3, 4) and m.valid.all()
    assert m.invalid_reasons == ()
    for obs in m.observers:
        assert tuple(m.metrics[obs]) == METRIC_NAMES
        for name, g in m.metrics[obs].items():
            assert g.shape == (3, 4), (obs, name)
            assert g.dtype == (bool if name == "stable" else float)
            with pytest.raises(ValueError):
                g[0, 0] = 0                              # read-only
    assert_no_nan(m)
    # rows are the error, columns the ratio: the IAE changes along both
    iae = m.metrics["fast"]["iae"]
    assert np.ptp(iae, axis=0).min() > 0 and np.ptp(iae, axis=1).min() > 0


def test_default_size_one_observer():
    base = Scenario()
    m = robustness_map(base, observers="slow")
    assert m.observers == ("slow",)
    assert m.shape == (50, 50)
    np.testing.assert_allclose(m.inertia_ratio, np.geomspace(0.05, 20.0, 50), rtol=1e-14)
    np.testing.assert_allclose(m.error, np.linspace(-0.5, 0.5, 50), rtol=0, atol=1e-15)
    assert_no_nan(m)
    for i, j in ((0, 0), (49, 49), (17, 31), (33, 4)):
        assert_cell_equals_simulate(m, "slow", i, j, base)


# ------------------------------------------------------------------ the key test
BASES = {
    "err_JL": Scenario(),
    "err_JM": Scenario(err_JL=-0.3, err_Ks=0.2, backlash=0.03, torque_limit=1.0,
                       disturbance_step=0.8, fast_cutoff_ratio=8.0),
    "err_Ks": Scenario(J_total=2.0, K_s=50.0, err_JM=-0.2, torque_limit=math.inf,
                       anti_windup=True, t_end=20.0, disturbance_time=10.0, slow_r=1.5),
}


@pytest.mark.parametrize("axis", sorted(BASES))
def test_cells_equal_independent_simulate(axis):
    base = BASES[axis]
    m = robustness_map(base, error_axis=axis, n_ratio=4, n_error=3)
    assert m.error_axis == axis
    assert m.valid.all()
    assert_no_nan(m)
    rng = np.random.default_rng(sum(map(ord, axis)))
    for obs in ("fast", "slow"):
        cells = {(0, 0), (2, 3)} | {(int(rng.integers(3)), int(rng.integers(4))) for _ in range(3)}
        for i, j in sorted(cells):
            assert_cell_equals_simulate(m, obs, i, j, base)
    # the two observers really are different maps
    assert not np.array_equal(m.metrics["fast"]["iae"], m.metrics["slow"]["iae"])


def test_pi_observer_and_sampled_controller():
    base = Scenario(sample_time=0.02, err_Ks=0.3)
    m = robustness_map(base, error_axis="err_Ks", n_ratio=3, n_error=2, observers=("pi", "fast"))
    for obs in m.observers:
        for i in range(2):
            assert_cell_equals_simulate(m, obs, i, 1, base)


ROW_BASES = {
    "err_JL": BASES["err_JM"].replace(sample_time=0.05, reference_path="ip"),
    "err_JM": BASES["err_JL"],
    "err_Ks": BASES["err_Ks"].replace(K_s=400.0),      # refined internal grid, varying steps
}


@pytest.mark.parametrize("axis", sorted(ROW_BASES))
def test_parameter_rows_equal_the_full_row_of_every_cell(axis):
    """The shortcut (one row per ratio, real plant and step count per cell) gives exactly the
    rows simulate_batch builds from each cell's own Scenario (parameter_row, check_steps)."""
    base = ROW_BASES[axis]
    ratios = np.geomspace(0.05, 20.0, 5)
    errors = np.linspace(-0.5, 0.5, 4)
    obs = ("fast", "slow", "pi")
    P, valid, _ = rob._parameter_rows(base, obs, axis, ratios, errors, 2001)
    assert valid.all()
    steps = set()
    for i, e in enumerate(errors):
        for j, r in enumerate(ratios):
            for k, o in enumerate(obs):
                s = base.replace(observer=o, inertia_ratio=float(r), **{axis: float(e)})
                n = check_steps(s, 2001)
                steps.add(n)
                full = parameter_row(s, n)
                np.testing.assert_array_equal(P[i, j, k], full)
                # the per-cell entries matter: the row at the base's own error is another row
                assert not np.array_equal(full, parameter_row(base.replace(
                    observer=o, inertia_ratio=float(r)), n))
    if axis == "err_Ks":
        assert len(steps) > 1                             # the step count did vary


def test_shortcut_builds_one_row_per_ratio_and_observer(monkeypatch):
    """parameter_row (design, observer) runs once per (ratio, observer), not per cell: the speed
    of a map depends on it."""
    calls = []

    def counted(s, n):
        calls.append(1)
        return parameter_row(s, n)

    monkeypatch.setattr(rob, "parameter_row", counted)
    robustness_map(Scenario(), n_ratio=4, n_error=10)
    assert len(calls) == 4 * 2


# ------------------------------------------------------------------ invalid ratios
def test_slow_r_without_design_gives_invalid_cells_and_no_nan():
    base = Scenario(slow_r=10.0)                          # valid at R0 = 1, not at small R0
    m = robustness_map(base, n_ratio=6, n_error=2)
    expected = []
    for r in m.inertia_ratio:
        try:
            Scenario(inertia_ratio=float(r), slow_r=10.0)
            expected.append(True)
        except ValueError:
            expected.append(False)
    assert True in expected and False in expected
    assert m.valid.tolist() == [expected, expected]
    assert any("slow_r" in msg for msg in m.invalid_reasons)
    assert_no_nan(m)
    for obs in m.observers:
        for j, ok in enumerate(expected):
            for i in range(2):
                if ok:
                    assert_cell_equals_simulate(m, obs, i, j, base)
                else:
                    assert not m.metrics[obs]["stable"][i, j]
                    for name in METRIC_NAMES[:-1]:
                        assert m.metrics[obs][name][i, j] == math.inf, name
                    with pytest.raises(ValueError, match="slow_r"):
                        m.scenario(obs, i, j)


# ------------------------------------------------------------------ nearest, progress
def test_nearest():
    m = robustness_map(Scenario(), n_ratio=5, n_error=4, observers=("fast",))
    r, e = m.inertia_ratio, m.error
    for i in range(4):
        for j in range(5):
            assert m.nearest(float(r[j]), float(e[i])) == (i, j)
    # just above the geometric mean of r[1], r[2]: nearest in log R0 is r[2]
    # (nearest in R0 itself would be r[1])
    x = math.sqrt(r[1] * r[2]) * 1.02
    assert abs(x - r[1]) < abs(x - r[2])
    assert m.nearest(x, 0.1) == (2, 2)
    assert m.nearest(math.sqrt(r[3] * r[4]) * 0.98, -0.2) == (1, 3)
    assert m.nearest(1000.0, 3.0) == (3, 4)
    assert m.nearest(1e-6, -3.0) == (0, 0)
    for bad in ((0.0, 0.0), (-1.0, 0.0), (math.nan, 0.0), (1.0, math.inf), ("1", 0.0)):
        with pytest.raises(ValueError, match="inertia_ratio|error"):
            m.nearest(*bad)


def test_progress_increasing_and_ends_at_one():
    calls = []
    m = robustness_map(Scenario(), n_ratio=6, n_error=5, progress=calls.append)
    assert len(calls) >= 5
    assert all(0.0 < c <= 1.0 for c in calls)
    assert all(a < b for a, b in zip(calls, calls[1:]))
    assert calls[-1] == 1.0
    assert m.valid.all()


def test_scenario_method_inputs():
    m = robustness_map(Scenario(), n_ratio=3, n_error=2, observers=("fast",))
    with pytest.raises(ValueError, match="observer"):
        m.scenario("slow", 0, 0)
    with pytest.raises(ValueError, match="i_error"):
        m.scenario("fast", 2, 0)
    with pytest.raises(ValueError, match="j_ratio"):
        m.scenario("fast", 0, -1)
    assert m.scenario("fast", np.int64(1), 2).err_JL == 0.5


# ------------------------------------------------------------------ bad inputs
BAD = [
    (dict(base=None), "base"),
    (dict(base={"inertia_ratio": 1.0}), "base"),
    (dict(error_axis="err_XX"), "error_axis"),
    (dict(error_axis="inertia_ratio"), "error_axis"),
    (dict(n_ratio=1), "n_ratio"),
    (dict(n_ratio=201), "n_ratio"),
    (dict(n_ratio=2.5), "n_ratio"),
    (dict(n_ratio=True), "n_ratio"),
    (dict(n_ratio="10"), "n_ratio"),
    (dict(n_error=0), "n_error"),
    (dict(n_error=-3), "n_error"),
    (dict(n_error=None), "n_error"),
    (dict(observers=("fast", "medium")), "observers"),
    (dict(observers=()), "observers"),
    (dict(observers=("fast", "fast")), "observers"),
    (dict(observers=None), "observers"),
    (dict(progress=5), "progress"),
    (dict(n_ratio=200, n_error=200, observers=("fast", "slow")), "n_ratio \\* n_error"),
    (dict(n_ratio=150, n_error=150, observers=("fast", "slow", "pi")), "n_ratio \\* n_error"),
]


@pytest.mark.parametrize("kwargs, name", BAD, ids=[f"{n}-{i}" for i, (_, n) in enumerate(BAD)])
def test_bad_inputs_raise_naming_the_argument(kwargs, name):
    kwargs = dict(kwargs)
    base = kwargs.pop("base", Scenario())
    with pytest.raises(ValueError, match=name):
        robustness_map(base, **kwargs)



def test_n_points_sets_the_cells_simulation_grid():
    base = Scenario()
    m = robustness_map(base, n_ratio=2, n_error=2, observers="fast", n_points=2001)
    assert m.n_points == 2001
    assert_cell_equals_simulate(m, "fast", 1, 0, base)
    with pytest.raises(ValueError, match="n_points"):
        robustness_map(base, n_ratio=2, n_error=2, n_points=5)
