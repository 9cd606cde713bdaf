"""twomass.identify and twomass.measurement against independent derivations.

Expected values come from: python-control state-space models written from the equations of
motion (``_reference.plant_ss``), exact ZOH discretization (``control.sample_system``), block
algebra solved per frequency, the stated true plants of the example files, and exact
(noise-free) responses, which a correct fit must return to round-off.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import control
import numpy as np
import pytest

import _reference as ref
import twomass as tm
from twomass import MeasurementError, identify, read_measurement
from twomass.design import design_fast, design_pi, design_slow
from twomass.examples import EXAMPLES, example_path, example_text
from twomass.identification import measured_margins, model_response
from twomass.measurement import MAX_BYTES, MIN_POINTS, FrequencyResponse, response_from_trace

PLANTS = [tm.TwoMassPlant(0.5, 0.5, 1.0, c_s=0.02),          # the paper's R0 = 1
          tm.TwoMassPlant(1 / 11, 10 / 11, 1.0, c_s=0.005),  # R0 = 10
          tm.TwoMassPlant(1.0, 0.1, 50.0, c_s=0.05),         # R0 = 0.1, other units
          tm.TwoMassPlant(0.5, 1.5, 1e4, c_s=2.0)]           # the mill of the examples


def _columns(w, h, coherence=None):
    cols = {"frequency_rad_s": w, "magnitude_abs": np.abs(h), "phase_rad": np.unwrap(np.angle(h))}
    if coherence is not None:
        cols["coherence"] = coherence
    return cols


def _grid(p, n=200):
    return p.omega_r * np.logspace(-1, 1, n) * 1.0123      # not exactly on ω_a, ω_r


@pytest.mark.parametrize("p", PLANTS, ids=lambda p: f"R0={p.inertia_ratio:.3g}")
def test_model_response_is_the_plant_of_the_equations_of_motion(p):
    w = _grid(p)
    sys_ = ref.real_plant_ss(p)[0, 0]                        # T_M -> ω_M, from Fig. 3
    expected = ref.evaluate(sys_, w) * np.exp(-1j * w * 2e-3)
    got = model_response(w, p.J_M, p.J_L, p.K_s, p.c_s, 2e-3)
    assert np.max(np.abs(got / expected - 1)) < 1e-10


@pytest.mark.parametrize("delay", [0.0, 0.3])
@pytest.mark.parametrize("p", PLANTS, ids=lambda p: f"R0={p.inertia_ratio:.3g}")
def test_an_exact_response_is_identified_to_round_off(p, delay):
    w = _grid(p)
    tau = delay / p.omega_r                                 # 0.3 rad of lag at ω_r
    h = ref.evaluate(ref.real_plant_ss(p)[0, 0], w) * np.exp(-1j * w * tau)
    fit = identify(_columns(w, h))
    got = fit.values
    for name, true in (("J_M", p.J_M), ("J_L", p.J_L), ("K_s", p.K_s), ("c_s", p.c_s)):
        assert got[name] == pytest.approx(true, rel=1e-7), name
    assert got["delay"] == pytest.approx(tau, abs=1e-9 / p.omega_r)
    assert fit.nrmse_db < -120                              # the residual is round-off
    # the intervals of a perfect fit are (nearly) points, and hold the value
    for name in ("J_M", "J_L", "K_s"):
        lo, hi = fit.ci[name]
        assert lo <= got[name] <= hi and hi - lo < 1e-6 * got[name]


def _noisy(p, tau, seed, snr_db=30.0, n=200):
    """The issue's benchmark case: 200 log-spaced points over 0.1 - 10 ω_r and complex
    noise of RMS |G| 10^(-SNR/20) at each point."""
    w = p.omega_r * np.logspace(-1, 1, n)
    rng = np.random.default_rng(seed)
    noise = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / math.sqrt(2)
    h = model_response(w, p.J_M, p.J_L, p.K_s, p.c_s, tau) * (1 + 10 ** (-snr_db / 20) * noise)
    return _columns(w, h)


def test_noisy_responses_meet_the_accuracy_and_the_intervals_hold_the_truth():
    """20 seeds at 30 dB SNR (the benchmark runs 100): each parameter within 2 %, and the
    true value inside its 95 % interval. With independent seeds and a true coverage of 95 %,
    17 or more of 20 inside has probability 0.98 (binomial); the interval method is wrong if
    it misses more often."""
    p, tau = PLANTS[0], 0.05
    inside = {k: 0 for k in ("J_M", "J_L", "K_s", "c_s", "delay")}
    true = {"J_M": p.J_M, "J_L": p.J_L, "K_s": p.K_s, "c_s": p.c_s, "delay": tau}
    for seed in range(20):
        fit = identify(_noisy(p, tau, seed))
        for name in ("J_M", "J_L", "K_s"):
            assert fit.values[name] == pytest.approx(true[name], rel=0.02), (seed, name)
        for name, (lo, hi) in fit.ci.items():
            inside[name] += lo <= true[name] <= hi
        # 30 dB SNR: the relative error per point is the noise, -30 dB
        assert fit.nrmse_db == pytest.approx(-30.0, abs=1.5)
    assert min(inside.values()) >= 17, inside


def test_arrays_in_are_the_file_in():
    """identify((omega, response)) is identify of the same response written as a CSV."""
    fr = read_measurement(example_path("frf_paper.csv"))
    a = identify((fr.omega, fr.response))
    b = identify(example_path("frf_paper.csv"))
    for name in ("J_M", "J_L", "K_s", "c_s"):
        assert a.values[name] == pytest.approx(b.values[name], rel=1e-12)
    with pytest.raises(MeasurementError, match="one length"):
        identify((fr.omega, fr.response[:-1]))


def test_fit_without_delay_leaves_it_zero():
    p = PLANTS[0]
    fit = identify(_noisy(p, 0.0, 3), delay=False)
    assert fit.delay == 0.0 and fit.ci["delay"] == (0.0, 0.0)
    assert fit.values["J_M"] == pytest.approx(p.J_M, rel=0.02)


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_the_examples_give_back_their_stated_plants(name):
    """The shipped measurements: a second mode outside the model (frf_mill), a Welch
    estimate (trace_mill); J_M, J_L and K_s within 2 %, the delay within 5 % (plus 0.1 ms)."""
    e = EXAMPLES[name]
    fit = identify(example_path(name))
    true = {"J_M": e.plant.J_M, "J_L": e.plant.J_L, "K_s": e.plant.K_s}
    for k, v in true.items():
        assert fit.values[k] == pytest.approx(v, rel=0.02), k
    assert fit.values["c_s"] == pytest.approx(e.plant.c_s, rel=0.15)
    assert fit.values["delay"] == pytest.approx(e.delay, rel=0.05, abs=1e-4)


def test_the_second_mode_is_left_out_of_the_fit():
    fit = identify(example_path("frf_mill.csv"))
    lo, hi = fit.band
    # the second mode's dip is at 140 Hz and the first resonance at 26 Hz: the band ends
    # at their geometric mean, √(26·140) ≈ 60 Hz
    assert hi / (2 * math.pi) == pytest.approx(math.sqrt(26.0 * 140.0), rel=0.03)
    assert fit.used.sum() < len(fit.measured)


def test_shipped_examples_are_what_the_script_writes():
    for name in EXAMPLES:
        assert example_path(name).read_text(encoding="utf-8") == example_text(name), name


def test_examples_are_package_data():
    from importlib.resources import files

    for name in EXAMPLES:
        assert (files("twomass") / "data" / name).is_file()


def test_welch_estimate_is_the_exact_sampled_response():
    """A long white-noise torque through the ZOH-sampled plant with no output noise: H₁ is
    the sampled system's own response G_d(e^{jωT}) (control.sample_system), away from the
    resonance and the anti-resonance, where the Hann window's leakage biases any
    finite-length estimate."""
    p = PLANTS[0]
    T = 2 * math.pi / p.omega_r / 40                       # 40 samples per resonance period
    sysd = control.sample_system(ref.real_plant_ss(p)[0, 0], T, method="zoh")
    rng = np.random.default_rng(5)
    n = 2 ** 17
    u = rng.standard_normal(n)
    t = np.arange(n) * T
    y = control.forced_response(sysd, t, u).outputs
    fr = response_from_trace(t, u, y, segments=16)
    z = np.exp(1j * fr.omega * T)
    exact = np.array([complex(sysd(zk)) for zk in z])
    far = (np.abs(fr.omega / p.omega_r - 1) > 0.3) & (np.abs(fr.omega / p.omega_a - 1) > 0.3)
    # and not the lowest decade of lines, where the integrator's random walk leaks through the
    # window (linear detrending removes only its trend)
    far &= fr.omega > 10 * fr.omega[0]
    assert np.max(np.abs(fr.response[far] / exact[far] - 1)) < 0.02
    assert np.min(fr.coherence[far]) > 0.95                 # no noise: coherent


def _open_loop_by_block_algebra(kind, real, w, P):
    """The open speed loop e -> ω_M of the paper's controller with the plant's response
    replaced by P, solved per frequency from the blocks of _reference (not twomass's
    polynomials): u = PI e, d̂ = O_T T_M + O_w ω_M, T_M = a u + b d̂, ω_M = P T_M."""
    nominal = tm.TwoMassPlant.normalized(real.inertia_ratio, real.J_total, real.K_s)
    d = {"fast": design_fast, "slow": design_slow, "pi": design_pi}[kind](nominal)
    if kind == "fast":
        a, b, J_n, w_o = d.K, 1 - d.K, nominal.J_M, 20 * nominal.omega_r
    elif kind == "slow":
        a, b, J_n, w_o = 1.0, 1.0, d.r * nominal.J_M, d.omega_o
    else:
        a, b, J_n, w_o = 1.0, 0.0, 1.0, 1.0
    pi = ref.evaluate(ref.pi_ss(d.Kp, d.KI), w)
    obs = ref.observer_ss(J_n, w_o)
    O_T, O_w = ref.evaluate(obs[0, 0], w), ref.evaluate(obs[0, 1], w)
    # T_M = a pi + b (O_T T_M + O_w P T_M)  ->  T_M = a pi / (1 - b O_T - b O_w P)
    T_M = a * pi / (1 - b * O_T - b * O_w * P)
    return P * T_M


@pytest.mark.parametrize("kind", ["fast", "slow", "pi"])
def test_open_loop_on_a_measured_plant_is_the_block_diagram(kind):
    p = tm.TwoMassPlant.normalized(2.0).with_losses(0.02, 0.0, 0.0)
    loop = tm.Scenario(inertia_ratio=2.0).replace(shaft_damping=0.02).loop(kind)
    w = np.logspace(-2, 2, 300) * 1.0137
    P = model_response(w, p.J_M, p.J_L, p.K_s, p.c_s, 0.07)      # a delayed "measurement"
    expected = _open_loop_by_block_algebra(kind, p, w, P)
    assert np.max(np.abs(loop.open_loop_on(w, P) / expected - 1)) < 1e-9


@pytest.mark.parametrize("kind", ["fast", "slow", "pi"])
def test_margins_on_a_dense_measurement_are_the_exact_margins(kind):
    """On the model's own response, densely sampled, the grid margins are the polynomial
    roots' margins (ClosedLoop.margins) to interpolation error: linear in ln ω on 4,000 points
    per 5 decades is ~1e-5 relative on these smooth curves."""
    sc = tm.Scenario(inertia_ratio=2.0, shaft_damping=0.05)
    loop = sc.loop(kind)
    p = sc.real_plant()
    w = np.logspace(-2, 3, 4000)
    fr = FrequencyResponse(w, model_response(w, p.J_M, p.J_L, p.K_s, p.c_s))
    exact, grid = loop.margins(), measured_margins(loop, fr)
    for name in ("gain_margin", "phase_margin", "omega_gain", "omega_phase"):
        e, g = getattr(exact, name), getattr(grid, name)
        if math.isinf(e) or math.isnan(e):
            assert math.isinf(g) or math.isnan(g), name
        else:
            assert g == pytest.approx(e, rel=1e-3), name


def test_a_delay_in_the_measurement_costs_phase_margin():
    """Under plain PI (L = C P: no observer loop closed on the plant) a measured delay τ
    lowers the phase margin by ω_c τ (in degrees) at an unchanged gain crossover ω_c
    (|e^{-jωτ}| = 1). (With an observer the delay also changes |L|: it is inside the
    observer's loop.)"""
    sc = tm.Scenario(inertia_ratio=2.0, shaft_damping=0.05)
    loop, p = sc.loop("pi"), sc.real_plant()
    w = np.logspace(-2, 3, 4000)
    tau = 0.05
    base = measured_margins(loop, FrequencyResponse(w, model_response(w, p.J_M, p.J_L, p.K_s,
                                                                       p.c_s)))
    late = measured_margins(loop, FrequencyResponse(w, model_response(w, p.J_M, p.J_L, p.K_s,
                                                                       p.c_s, tau)))
    assert late.omega_phase == pytest.approx(base.omega_phase, rel=1e-6)
    assert base.phase_margin - late.phase_margin == pytest.approx(
        math.degrees(base.omega_phase * tau), rel=1e-3)


def test_use_this_plant_gives_a_scenario_of_the_identified_plant():
    fit = identify(example_path("frf_paper.csv"))
    sc = tm.Scenario(**fit.scenario_fields(), err_JM=0.0, err_JL=0.0, err_Ks=0.0)
    real = sc.real_plant()
    for name in ("J_M", "J_L", "K_s", "c_s"):
        assert getattr(real, name) == pytest.approx(getattr(fit.plant, name), rel=1e-12)


# --- bad input: each refused with its line and column named -----------------------------

GOOD = example_path("frf_paper.csv").read_text()
HEADER, *ROWS = [ln for ln in GOOD.splitlines() if not ln.startswith("#")]
FIRST = 5                                   # the file's line of ROWS[0] (3 comments, header)


def _file(rows, header=HEADER, comments=("# c",) * 3):
    return ("\n".join([*comments, header, *rows]) + "\n").encode()


def _replace(k, cell, value):
    rows = list(ROWS)
    cells = rows[k].split(",")
    cells[cell] = value
    rows[k] = ",".join(cells)
    return rows


BAD = {
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(100), None, None, "binary"),
    "not utf-8": (b"frequency_hz,magnitude_db\n\xff\xfe1,2\n", None, None, "UTF-8"),
    "empty": (b"", None, None, "empty"),
    "prose": (b"Dear drive engineer,\nplease find the data attached.\n", 1, None,
              "not a measurement CSV"),
    "missing column": (_file([",".join(r.split(",")[:2]) for r in ROWS],
                             "frequency_hz,magnitude_db"), 4, None, "missing column phase_deg"),
    "extra column": (_file([r + ",1" for r in ROWS], HEADER + ",torque"), 4, "torque",
                     "extra column 'torque'"),
    "unknown unit": (_file(ROWS, HEADER.replace("frequency_hz", "frequency [kHz]")), 4,
                     "frequency [kHz]", "unit 'khz'"),
    "text cell": (_file(_replace(10, 2, "abc")), FIRST + 10, "phase_deg",
                  "'abc' is not a finite number"),
    "NaN": (_file(_replace(7, 1, "nan")), FIRST + 7, "magnitude_db", "not a finite number"),
    "empty cell": (_file(_replace(3, 0, "")), FIRST + 3, "frequency_hz", "empty cell"),
    "short row": (_file(ROWS[:5] + ["1.0,2.0"] + ROWS[6:]), FIRST + 5, None,
                  "2 values where the header has 3 columns"),
    "duplicate frequency": (_file(_replace(12, 0, ROWS[11].split(",")[0])), FIRST + 12,
                            "frequency_hz", "repeats the line before"),
    "decreasing frequency": (_file(ROWS[:20] + [ROWS[25]] + ROWS[21:25] + [ROWS[20]]
                                   + ROWS[26:]), FIRST + 21, "frequency_hz", "is below"),
    "too few": (_file(ROWS[:MIN_POINTS - 1]), None, None, f"at least {MIN_POINTS}"),
    "coherence out of range": (_file([r + ",1.5" for r in ROWS], HEADER + ",coherence"),
                               FIRST, "coherence", "not in [0, 1]"),
    "too large": (b"# " + b"x" * MAX_BYTES + b"\n" + _file(ROWS), None, None, "MB"),
    # a parameter file of 100 kB sent as a measurement (the fuzz's case): its header cell of
    # 100,000 spaces took 75 s in a backtracking regular expression
    "long line": (_file(ROWS[:30] + ["1," * 100_000] + ROWS[30:]), FIRST + 30, None,
                  "a line of 200000 characters"),
    "long header cell": (b'{"t_end": 50' + b" " * 100_000 + b"}", 1, None,
                         "a column name of 100013 characters"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_are_refused_naming_line_and_column(case):
    data, line, column, text = BAD[case]
    with pytest.raises(MeasurementError) as info:
        identify(data)
    err = info.value
    assert text in str(err)
    assert err.line == line and err.column == column
    if line:
        assert str(err).startswith(f"line {line}")


def test_no_resonance_in_the_band_is_refused():
    w = np.logspace(-1, 1, 100)
    h = 1 / (1j * w * 2.0)                                  # a rigid body: J = 2, no mode
    with pytest.raises(MeasurementError, match="no resonance in the measured band"):
        identify(_columns(w, h))


def test_a_band_without_the_mode_is_refused():
    with pytest.raises(MeasurementError, match="band must hold the first mode"):
        identify(example_path("frf_paper.csv"), band=(1.0, 3.0))


def test_trace_with_uneven_sampling_is_refused_at_its_line():
    text = example_path("trace_mill.csv").read_text().splitlines()
    body = [ln for ln in text if not ln.startswith("#")]
    cells = body[101].split(",")
    cells[0] = f"{float(cells[0]) + 0.0007:.4f}"           # sample 100 taken 0.7 ms late
    body[101] = ",".join(cells)
    with pytest.raises(MeasurementError, match="not uniform") as info:
        identify("\n".join(body).encode())
    assert info.value.line == 102 and info.value.column == "t"


def test_trace_without_excitation_is_refused():
    t = np.arange(4000) * 1e-3
    with pytest.raises(MeasurementError, match="no excitation"):
        identify({"t": t, "T_M": np.ones_like(t), "omega_M": np.sin(t)})


def test_units_in_the_header_are_converted():
    """The same response written in rad/s, linear magnitude and radians, or with bracketed
    units, reads as the file in Hz, dB and degrees."""
    a = read_measurement(example_path("frf_paper.csv"))
    f = a.omega / (2 * math.pi)
    b = read_measurement({"frequency [Hz]": f, "magnitude (dB)": 20 * np.log10(abs(a.response)),
                          "phase [rad]": np.unwrap(np.angle(a.response))})
    c = read_measurement(_columns(a.omega, a.response))
    for other in (b, c):
        assert np.allclose(other.omega, a.omega, rtol=1e-12)
        assert np.allclose(other.response, a.response, rtol=1e-9)


def test_a_response_round_trips_through_its_csv():
    a = read_measurement(example_path("frf_mill.csv"))
    b = read_measurement(a.to_csv().encode())
    assert np.allclose(b.omega, a.omega, rtol=1e-9)
    assert np.allclose(b.response, a.response, rtol=1e-8)
    assert np.allclose(b.coherence, a.coherence)


def test_cli_prints_the_issue_keys_as_json():
    out = subprocess.run([sys.executable, "-m", "twomass.cli", "identify",
                          str(example_path("frf_mill.csv")), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert {"J_M", "J_L", "K_s", "c_s", "delay", "ci", "nrmse_db"} <= set(report)
    assert set(report["ci"]) == {"J_M", "J_L", "K_s", "c_s", "delay"}
    e = EXAMPLES["frf_mill.csv"]
    assert report["K_s"] == pytest.approx(e.plant.K_s, rel=0.02)


@pytest.mark.parametrize("args, text", [
    (["README.md"], "not a measurement CSV"),
    (["no-such-file.csv"], "cannot read"),
    ([str(example_path("frf_paper.csv")), "--band", "1", "x"], "--band"),
    ([str(example_path("frf_paper.csv")), "--band", "0", "1"], "--band must be > 0"),
])
def test_cli_errors_are_one_line_without_traceback(args, text):
    out = subprocess.run([sys.executable, "-m", "twomass.cli", "identify", *args],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert text in out.stderr and "Traceback" not in out.stderr
