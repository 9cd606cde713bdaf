"""Dashboard features beyond the paper: robustness map, variants, import, sampled Bode, theory."""
import math

import numpy as np
import pytest

import twomass as tm


@pytest.fixture()
def dash(app_on_path):
    from twomass_app.dashboard import Dashboard

    return Dashboard()


def test_robustness_cells_equal_simulate_and_a_click_loads_the_cell(dash):
    from twomass_app.robustness_view import BEYOND

    view = dash.robustness
    view.n.value = 10
    view.axis.value = "err_Ks"
    seen = []
    m = view.compute_now(progress=seen.append)
    assert seen[-1] == 1.0
    img = np.asarray(view.sources["slow"].data["image"][0])
    assert img.shape == (10, 10) and np.all(np.isfinite(img))
    for i, j in ((0, 0), (4, 7), (9, 3)):
        scen = dash.state.scenario("slow").replace(inertia_ratio=float(m.inertia_ratio[j]),
                                                  err_Ks=float(m.error[i]))
        want = tm.simulate(scen, n_points=m.n_points).metrics["overshoot"]
        assert img[i, j] == (want if math.isfinite(want) else BEYOND)

    class Tap:
        x, y = math.log10(m.inertia_ratio[7]), m.error[2]
    view._tap("fast", Tap())
    assert dash.state.inertia_ratio == pytest.approx(m.inertia_ratio[7], rel=1e-12)
    assert dash.state.err_Ks == pytest.approx(m.error[2], rel=1e-12)
    assert dash.main_tabs.active == 0
    np.testing.assert_array_equal(dash.figs["fast"].time.data["omega_L"],
                                  tm.simulate(dash.state.scenario("fast")).omega_L)


def test_variants_table_rows_are_the_simulations_of_each_variant(dash):
    from twomass_app.dashboard import MAIN_TABS

    dash.main_tabs.active = MAIN_TABS.index("Variants")
    data = dash.variants_source.data
    k = data["variant"].index("Yuki: H = √5")
    yuki = tm.simulate(dash.state.scenario("fast").replace(fast_H=math.sqrt(5)))
    assert data["fast_overshoot"][k] == f"{yuki.metrics['overshoot']:.1%}"
    k = data["variant"].index("I-P reference path")
    ip = tm.simulate(dash.state.scenario("slow").replace(reference_path="ip"))
    assert data["slow_overshoot"][k] == f"{ip.metrics['overshoot']:.1%}"
    dash.state.err_JL = -0.2                              # recomputed while the tab is open
    data = dash.variants_source.data
    k = data["variant"].index("as set")
    now = tm.simulate(dash.state.scenario("fast"))
    assert data["fast_overshoot"][k] == f"{now.metrics['overshoot']:.1%}"


def test_imported_parameter_file_applies_like_a_link(dash):
    from twomass_app import exports

    values = dash.state.values()
    values.update(inertia_ratio=5.0, fast_H=math.sqrt(5), reference_path="ip",
                  torque_limit=math.inf, view="slow")
    text = exports.params_json(values)
    notices = dash.apply_values(*exports.params_from_json(text))
    assert notices == []
    assert dash.state.values() == values
    notices = dash.apply_values(*exports.params_from_json('{"inertia_ratio": "abc"}'))
    assert any("inertia_ratio" in n for n in notices) and dash.notice.visible


def test_sampled_time_gives_the_discrete_bode_below_nyquist(dash):
    dash.state.sample_time = 0.05
    dash.tabs["fast"].active = 1
    w = np.asarray(dash.figs["fast"].freq.data["w"], dtype=float)
    assert w.max() < math.pi / 0.05 and w.size > 100
    loop = tm.sampled_loop(dash.state.scenario("fast"))
    want = 20 * np.log10(np.abs(loop.frequency_response(w, ("plant_observed",))["plant_observed"]))
    np.testing.assert_allclose(dash.figs["fast"].freq.data["obs_db"], want, rtol=1e-4, atol=1e-4)
    cont = dash.state.scenario("fast").replace(sample_time=0.0).loop()
    gap = np.abs(want - 20 * np.log10(np.abs(cont.frequency_response(w, ("plant_observed",))["plant_observed"])))
    assert gap.max() > 0.1                                  # the discrete loop really differs


def test_theory_tab_is_built_when_first_opened(dash):
    from twomass_app.dashboard import MAIN_TABS

    assert dash.theory_box.objects == []
    dash.main_tabs.active = MAIN_TABS.index("Theory")
    assert len(dash.theory_box.objects) == 1
