"""`twomass design`: JSON schema, values, table output and argument errors."""
import json
import math
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

import _reference as ref
from _reference import approx
from twomass import Scenario, ScenarioError, TwoMassPlant
from twomass.cli import main
from twomass.scenario import BOUNDS

SQ2, SQ5 = math.sqrt(2.0), math.sqrt(5.0)


def console_script():
    exe = Path(sys.executable).with_name("twomass")
    if exe.exists():
        return str(exe)
    found = shutil.which("twomass")
    assert found, "the twomass console script is not installed"
    return found


ENTRY_POINTS = {"module": [sys.executable, "-m", "twomass.cli"], "script": [console_script()]}


def run(entry, *args):
    return subprocess.run(ENTRY_POINTS[entry] + list(args), capture_output=True, text=True,
                          timeout=60, cwd=os.path.dirname(__file__))


def strict_json(text):
    def bad(c):
        raise ValueError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module", params=list(ENTRY_POINTS))
def report_r1(request):
    res = run(request.param, "design", "--inertia-ratio", "1.0", "--json")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    return strict_json(res.stdout)


SCHEMA = {
    "plant": {"J_M", "J_L", "K_s", "inertia_ratio", "omega_a", "omega_r", "resonance_ratio"},
    "fast": {"K", "H", "R", "Kp", "KI", "tau", "gamma", "poles"},
    "slow": {"omega_o", "omega_c", "Kp", "KI", "r", "tau", "gamma", "poles"},
}


def test_schema(report_r1):
    assert set(report_r1) == set(SCHEMA)
    for section, keys in SCHEMA.items():
        assert set(report_r1[section]) == keys, section
        for key, value in report_r1[section].items():
            if key == "gamma":
                assert isinstance(value, list) and all(isinstance(g, float) for g in value)
            elif key == "poles":
                assert all(isinstance(z, list) and len(z) == 2
                           and all(isinstance(c, float) for c in z) for z in value)
            else:
                assert isinstance(value, (int, float)) and not isinstance(value, bool), key


def test_plant_values(report_r1):
    pl = report_r1["plant"]
    assert pl["J_M"] == approx(0.5, rel=1e-15)
    assert pl["J_L"] == approx(0.5, rel=1e-15)
    assert pl["K_s"] == 1.0
    assert pl["inertia_ratio"] == approx(1.0, rel=1e-15)
    assert pl["omega_a"] == approx(SQ2, rel=1e-15)          # sqrt(K_s/J_L)
    assert pl["omega_r"] == approx(2.0, rel=1e-15)          # sqrt(K_s(1/J_M + 1/J_L))
    assert pl["resonance_ratio"] == approx(SQ2, rel=1e-15)  # sqrt(1 + R0)


def test_fast_values(report_r1):
    f = report_r1["fast"]
    wa = SQ2
    assert f["gamma"] == approx([2.5, 2.0, 2.0], rel=1e-12)
    assert f["K"] == approx(11 / 5, rel=1e-13)
    assert f["H"] == approx(0.8 * SQ5, rel=1e-13)
    assert f["R"] == approx(11 / 5, rel=1e-13)
    assert f["tau"] == approx(5 * SQ2 / 2 / wa, rel=1e-13)
    assert f["Kp"] == approx(10 * SQ2 / 11 * 0.5 * wa, rel=1e-13)
    assert f["KI"] == approx(4 / 11 * 0.5 * wa ** 2, rel=1e-13)
    poles = np.array([complex(re, im) for re, im in f["poles"]])
    assert len(poles) == 4 and np.all(poles.real < 0)
    q, Kp, KI = 5 / 16, 10 * SQ2 / 11, 4 / 11                         # eq. (15)
    eq15 = [q, Kp * (1 - q), 1 + KI * (1 - q), Kp * (1 - q), KI * (1 - q)]
    assert ref.match_roots(poles, np.roots(eq15) * wa, 1e-10)


def slow_closed_loop_poly(plant, s):
    blocks = ref.blocks(plant, 1.0, 1.0, s["r"] * plant.J_M, s["omega_o"], s["Kp"], s["KI"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys_ = control.interconnect(blocks, inputs=["w_ref", "T_L"], outputs=["w_M", "w_L"])
    return ref.char_poly(sys_)


def test_slow_values(report_r1):
    s = report_r1["slow"]
    assert s["r"] == approx(2.0, rel=1e-15)                  # r = p = 1 + R0
    poles = np.array([complex(re, im) for re, im in s["poles"]])
    assert len(poles) == 5 and np.all(poles.real < 0)
    expected = slow_closed_loop_poly(TwoMassPlant(0.5, 0.5, 1.0), s)
    np.testing.assert_allclose(np.real(np.poly(poles)), expected, rtol=1e-9)
    assert s["gamma"] == approx(ref.indices(np.real(np.poly(poles))), rel=1e-9)
    assert s["gamma"][:3] == approx([2.5, 2.0, 2.0], rel=1e-10)
    tau, A, B = ref.paper_slow_constants()
    assert s["gamma"][3] / 2.0 == approx(A ** 2 / (B * (tau + B)), rel=1e-10)
    assert s["tau"] == approx(tau / SQ2, rel=1e-10)
    assert s["KI"] == approx(s["Kp"] * s["omega_c"], rel=1e-13)


def test_entry_points_agree():
    a = run("module", "design", "--inertia-ratio", "2.5", "--json")
    b = run("script", "design", "--inertia-ratio", "2.5", "--json")
    assert a.returncode == b.returncode == 0
    assert strict_json(a.stdout) == strict_json(b.stdout)


def in_process(capsys, *args):
    assert main(list(args)) == 0
    out = capsys.readouterr()
    assert out.err == ""
    return out.out


def test_slow_r_honoured(capsys):
    rep = strict_json(in_process(capsys, "design", "--inertia-ratio", "1.0", "--slow-r", "3.0",
                                 "--json"))
    s = rep["slow"]
    assert s["r"] == 3.0
    default = strict_json(in_process(capsys, "design", "--inertia-ratio", "1.0", "--json"))["slow"]
    assert s["omega_o"] != approx(default["omega_o"], rel=1e-3)
    assert s["gamma"][:3] == approx([2.5, 2.0, 2.0], rel=1e-9)
    assert s["tau"] == approx(default["tau"], rel=1e-10)        # τ does not depend on r
    expected = slow_closed_loop_poly(TwoMassPlant(0.5, 0.5, 1.0), s)
    poles = np.array([complex(re, im) for re, im in s["poles"]])
    np.testing.assert_allclose(np.real(np.poly(poles)), expected, rtol=1e-9)


@pytest.mark.parametrize("R0, J, Ks", [(1.0, 4.0, 9.0), (0.2, 1e-2, 3e2), (5.0, 30.0, 0.5)])
def test_J_total_and_K_s_scaling(capsys, R0, J, Ks):
    base = strict_json(in_process(capsys, "design", "--inertia-ratio", str(R0), "--json"))
    rep = strict_json(in_process(capsys, "design", "--inertia-ratio", str(R0), "--J-total", str(J),
                                 "--K-s", str(Ks), "--json"))
    J_L = J * R0 / (1 + R0)
    wa = math.sqrt(Ks / J_L)
    wa0 = math.sqrt((1 + R0) / R0)
    pl = rep["plant"]
    assert pl["J_M"] == approx(J / (1 + R0), rel=1e-14)
    assert pl["J_L"] == approx(J_L, rel=1e-13)
    assert pl["K_s"] == Ks
    assert pl["omega_a"] == approx(wa, rel=1e-13)
    k = wa / wa0                                   # time scale between the two plants
    f, f0 = rep["fast"], base["fast"]
    assert f["K"] == approx(f0["K"], rel=1e-13)
    assert f["tau"] == approx(f0["tau"] / k, rel=1e-12)
    assert f["Kp"] == approx(f0["Kp"] * J * k, rel=1e-12)       # ∝ J_L ω_a
    assert f["KI"] == approx(f0["KI"] * J * k ** 2, rel=1e-12)  # ∝ J_L ω_a^2
    s, s0 = rep["slow"], base["slow"]
    assert s["r"] == approx(s0["r"], rel=1e-14)
    assert s["r"] == approx(1 + R0, rel=1e-14)
    assert s["omega_o"] == approx(s0["omega_o"] * k, rel=1e-12)
    assert s["omega_c"] == approx(s0["omega_c"] * k, rel=1e-12)
    assert s["Kp"] == approx(s0["Kp"] * J * k, rel=1e-12)       # ∝ J_total ω_a
    assert s["KI"] == approx(s0["KI"] * J * k ** 2, rel=1e-12)
    assert s["tau"] == approx(s0["tau"] / k, rel=1e-12)
    assert s["gamma"] == approx(s0["gamma"], rel=1e-10)
    for sec in ("fast", "slow"):
        scaled = [complex(*z) / k for z in rep[sec]["poles"]]
        assert ref.match_roots(scaled, [complex(*z) for z in base[sec]["poles"]], 1e-10)


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_table_output(entry):
    res = run(entry, "design", "--inertia-ratio", "2.0")
    assert res.returncode == 0 and res.stderr == ""
    js = strict_json(run(entry, "design", "--inertia-ratio", "2.0", "--json").stdout)
    sections, current = {}, None
    for line in res.stdout.splitlines():
        if not line.strip():
            continue
        if line.startswith("[") and line.rstrip().endswith("]"):
            current = line.strip()[1:-1]
            sections[current] = {}
            continue
        key, value = line.split(None, 1)
        sections[current][key] = value.strip()
    assert list(sections) == ["plant", "fast", "slow"]
    for sec, keys in SCHEMA.items():
        assert set(sections[sec]) == keys
        for key in keys - {"gamma", "poles"}:
            assert float(sections[sec][key]) == approx(js[sec][key], rel=1e-9), (sec, key)
        if sec == "plant":
            continue
        gam = [float(g) for g in sections[sec]["gamma"].split(",")]
        assert gam == approx(js[sec]["gamma"], rel=1e-5)
        poles = [complex(z.strip()) for z in sections[sec]["poles"].split(",")]
        assert poles == approx([complex(*z) for z in js[sec]["poles"]], rel=1e-5, abs=1e-12)


BAD = [
    ["--inertia-ratio", "abc"],
    ["--inertia-ratio", "-1"],
    ["--inertia-ratio", "0"],
    ["--inertia-ratio", "nan"],
    ["--inertia-ratio", "inf"],
    ["--inertia-ratio", "-inf"],
    ["--inertia-ratio", "1e400"],
    [],
    ["--inertia-ratio"],
    ["--inertia-ratio", "1", "--slow-r", "100"],
    ["--inertia-ratio", "1", "--slow-r", "0"],
    ["--inertia-ratio", "1", "--slow-r", "-2"],
    ["--inertia-ratio", "1", "--slow-r", "nan"],
    ["--inertia-ratio", "1", "--J-total", "-2"],
    ["--inertia-ratio", "1", "--J-total", "x"],
    ["--inertia-ratio", "1", "--K-s", "0"],
    ["--inertia-ratio", "1", "--K-s", "inf"],
    ["--inertia-ratio", "1", "--bogus"],
]


def check_error(res):
    assert res.returncode == 2
    assert res.stdout == ""
    assert "Traceback" not in res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].strip(), res.stderr
    assert res.stderr.endswith("\n")
    assert "error" in lines[0]


@pytest.mark.parametrize("args", BAD, ids=lambda a: " ".join(a) or "missing")
def test_bad_arguments(args, capsys):
    """main() in-process: exit 2, nothing on stdout, one error line (the processes: below)."""
    with pytest.raises(SystemExit) as info:
        main(["design", *args])
    out = capsys.readouterr()
    check_error(subprocess.CompletedProcess(args, info.value.code, out.out, out.err))


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
@pytest.mark.parametrize("args", [BAD[0], BAD[9]], ids=" ".join)    # argparse's, Scenario's
def test_bad_arguments_in_a_process(entry, args):
    check_error(run(entry, "design", *args))


def test_error_names_the_field(capsys):
    for args, word in ((["--inertia-ratio", "-1"], "inertia_ratio"),
                       (["--inertia-ratio", "abc"], "--inertia-ratio"),
                       (["--inertia-ratio", "1", "--slow-r", "0"], "r must be"),
                       (["--inertia-ratio", "1", "--J-total", "-2"], "J_total"),
                       (["--inertia-ratio", "1", "--K-s", "0"], "K_s")):
        with pytest.raises(SystemExit) as info:
            main(["design", *args])
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert word in err and err.count("\n") == 1


def test_no_command():
    res = subprocess.run(ENTRY_POINTS["module"], capture_output=True, text=True, timeout=60)
    check_error(res)


# -- issue 12: overflow, the Scenario bounds, ASCII numbers only ------------------------------
def in_process_error(capsys, *args):
    """main() in-process on bad arguments: the one stderr line (exit code 2 asserted)."""
    with pytest.raises(SystemExit) as info:
        main(["design", *args])
    assert info.value.code == 2
    out = capsys.readouterr()
    assert out.out == "" and "Traceback" not in out.err
    assert out.err.endswith("\n") and out.err.count("\n") == 1, out.err
    return out.err


OVERFLOW = [
    (["--fast-H", "1e308"], "--fast-H"),
    (["--gamma1", "1e200"], "--gamma1"),
    (["--gamma2", "1e200"], "--gamma2"),
    (["--gamma3", "1e200"], "--gamma3"),
    (["--J-total", "1e308", "--K-s", "1e-308"], "--J-total"),
    (["--K-s", "1e-308"], "--K-s"),
    (["--J-total", "1e-308"], "--J-total"),
    (["--slow-r", "1e308"], "--slow-r"),
    (["--inertia-ratio", "1e308"], "--inertia-ratio"),
]


@pytest.mark.parametrize("args, option", OVERFLOW, ids=[" ".join(a) for a, _ in OVERFLOW])
def test_extreme_values_are_one_line_errors(args, option, capsys):
    err = in_process_error(capsys, "--inertia-ratio", "1", *args)
    assert option in err, err


@pytest.mark.parametrize("args", [OVERFLOW[0][0], OVERFLOW[4][0]], ids=lambda a: " ".join(a))
def test_extreme_values_subprocess(args):
    check_error(run("module", "design", "--inertia-ratio", "1", *args))


DESIGN_FIELDS = ["inertia_ratio", "J_total", "K_s", "slow_r", "fast_H", "gamma1", "gamma2",
                 "gamma3"]
OPTION = {"inertia_ratio": "--inertia-ratio", "J_total": "--J-total", "K_s": "--K-s",
          "slow_r": "--slow-r", "fast_H": "--fast-H", "gamma1": "--gamma1", "gamma2": "--gamma2",
          "gamma3": "--gamma3"}


def _outside(name):
    lo, hi = BOUNDS[name]
    return [math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf), -hi, 2 * hi]


@pytest.mark.parametrize("name", DESIGN_FIELDS)
def test_scenario_bounds_apply(name, capsys):
    """The design takes exactly what a Scenario takes: same ranges, same message."""
    for value in _outside(name):
        with pytest.raises(ScenarioError) as info:
            Scenario(**{name: value})
        err = in_process_error(capsys, "--inertia-ratio", "1", f"{OPTION[name]}={value!r}")
        assert OPTION[name] in err and str(info.value) in err, err


def test_gamma_below_bound_refused(capsys):
    err = in_process_error(capsys, "--inertia-ratio", "1", "--gamma1", "1")
    assert "--gamma1" in err and "gamma1 must be in [1.05, 10]" in err


@pytest.mark.parametrize("name", DESIGN_FIELDS)
def test_bounds_are_closed(name, capsys):
    """Each bound itself passes the argument check (it may still admit no design)."""
    for value in BOUNDS[name]:
        args = ["design", "--inertia-ratio", "1", OPTION[name], repr(value), "--json"]
        try:
            code = main(args)
        except SystemExit as exc:
            code = exc.code
        out = capsys.readouterr()
        assert "must be in" not in out.err, out.err
        assert code == 0 or "design" in out.err, out.err


CORNERS = [(R, J, K) for R in BOUNDS["inertia_ratio"] for J in BOUNDS["J_total"]
           for K in BOUNDS["K_s"]]


@pytest.mark.parametrize("R, J, K", CORNERS)
@pytest.mark.parametrize("extra", [[], ["--fast-H", "10", "--gamma1", "10", "--gamma2", "10",
                                        "--gamma3", "10"], ["--slow-r", "0.01"],
                                   ["--fast-H", "1.01", "--gamma1", "1.05"]],
                         ids=["default", "max", "slow-r-min", "min"])
def test_corners_of_the_bounds(R, J, K, extra, capsys):
    """At the corners of the ranges: a report, or one line naming why (never a traceback)."""
    args = ["design", "--inertia-ratio", repr(R), "--J-total", repr(J), "--K-s", repr(K),
            *extra, "--json"]
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    if code == 0:
        strict_json(out.out)
    else:
        assert code == 2 and out.out == "" and out.err.count("\n") == 1, out.err


def _digits(text, zero):
    return "".join(chr(ord(zero) + int(c)) if c.isdigit() else c for c in text)


VALID = {"inertia_ratio": "2.5", "J_total": "3.0", "K_s": "4.0", "slow_r": "2.0",
         "fast_H": "2.25", "gamma1": "3.0", "gamma2": "2.5", "gamma3": "2.25"}
EXOTIC_FORMS = {
    "arabic-indic": lambda t: _digits(t, "\u0660"),
    "fullwidth": lambda t: _digits(t, "\uff10"),
    "devanagari": lambda t: _digits(t, "\u0966"),
    "underscore": lambda t: t + "_0",
    "leading-underscore": lambda t: "0_" + t,
    "nbsp": lambda t: "\u00a0" + t,
}


@pytest.mark.parametrize("form", list(EXOTIC_FORMS))
@pytest.mark.parametrize("name", DESIGN_FIELDS)
def test_exotic_number_forms_refused(name, form, capsys):
    text = EXOTIC_FORMS[form](VALID[name])
    assert float(text) == float(VALID[name])            # what float() would have accepted
    base = [] if name == "inertia_ratio" else ["--inertia-ratio", "1"]
    main(["design", *base, OPTION[name], VALID[name], "--json"])   # the ASCII form is fine
    capsys.readouterr()
    err = in_process_error(capsys, *base, OPTION[name], text)
    assert OPTION[name] in err and "ASCII" in err, err


@pytest.mark.parametrize("text", ["\u0661"])
def test_exotic_number_forms_subprocess(text):
    res = run("script", "design", "--inertia-ratio", text)
    check_error(res)
    assert "--inertia-ratio" in res.stderr
