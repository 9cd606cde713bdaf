"""The Theory tab: the paper's values against twomass, equation numbers against the paper,
and the equations drawn as MathML by headless Chromium (no math library).

The browser test serves tests/apps/theory_app.py (the tab alone) so it does not depend on
the dashboard's layout.
"""
from __future__ import annotations

import importlib
import math
import re
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest
from conftest import REPO_ROOT

import twomass as tm

pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")

SQ2, SQ5 = math.sqrt(2.0), math.sqrt(5.0)
PAPER = REPO_ROOT.parent / "shared" / "paper" / "hori-fast-slow-dob.txt"
THEORY_APP = Path(__file__).resolve().parent / "apps" / "theory_app.py"
TIMEOUT_MS = 60_000


@pytest.fixture(scope="module")
def th():
    return importlib.import_module("twomass_app.theory")


# -- numbers ---------------------------------------------------------------------------
@pytest.mark.parametrize("R0", [0.2, 1.0, 2.0, 5.0])
def test_paper_values_match_twomass(th, R0):
    rows = th.paper_values(R0)
    by = {(r["design"], r["quantity"]): r for r in rows}
    assert all(r["formula_ok"] for r in rows), [r for r in rows if not r["formula_ok"]]

    def val(design, quantity):
        return by[(design, quantity)]["twomass"]

    # fast design, eqs. (9), (20)-(23): exact forms to 1e-12
    assert val("fast", "q = 1/H²") == pytest.approx(5 / 16, abs=1e-12)
    assert val("fast", "H (resonance ratio)") == pytest.approx(0.8 * SQ5, abs=1e-12)
    assert val("fast", "R = J_L/J_M") == pytest.approx(11 / 5, abs=1e-12)
    assert val("fast", "J_M : J_L") == pytest.approx(5 / 11, abs=1e-12)
    assert val("fast", "τ (normalized)") == pytest.approx(5 * SQ2 / 2, abs=1e-12)
    assert val("fast", "Kp (normalized)") == pytest.approx(10 * SQ2 / 11, abs=1e-12)
    assert val("fast", "KI (normalized)") == pytest.approx(4 / 11, abs=1e-12)
    assert val("fast", f"K at R0 = {R0:g}") == pytest.approx(11 / (5 * R0), rel=1e-12)
    # slow design, eqs. (36)-(43)
    tau = math.sqrt(25 + 10 * SQ5)
    A, B = 9 + 4 * SQ5, tau * (1 + 0.8 * SQ5)
    assert val("slow", "τ (normalized)") == pytest.approx(tau, abs=1e-12)
    assert val("slow", "A") == pytest.approx(A, abs=1e-12)
    assert val("slow", "B") == pytest.approx(B, abs=1e-12)
    w_o = val("slow", "ω_o (normalized)")
    assert B * w_o ** 3 - A * w_o ** 2 + tau * w_o - 1 == pytest.approx(0, abs=1e-12)
    assert w_o == pytest.approx(0.324919696232906, abs=1e-12)
    Kp = val("slow", "Kp (normalized)")
    assert Kp == pytest.approx(A / B - w_o, abs=1e-12) and round(Kp, 4) == 0.6100
    assert val("slow", "ω_c (normalized)") == pytest.approx(1 / (B * Kp * w_o), abs=1e-12)
    assert round(val("slow", "ω_c (normalized)"), 4) == 0.2629
    assert val("slow", "γ4 / p") == pytest.approx(0.643428069454515, abs=1e-12)
    for d, eqs in (("fast", (2.5, 2, 2)), ("slow", (2.5, 2, 2))):
        for i, g in enumerate(eqs):
            assert val(d, f"γ{i + 1} achieved") == pytest.approx(g, abs=1e-12)
    # and these are twomass's own numbers, computed now
    fast = tm.design_fast(tm.TwoMassPlant.normalized(R0))
    slow = tm.design_slow(tm.TwoMassPlant.normalized(R0))
    assert val("fast", "Kp (normalized)") == fast.Kp_n
    assert val("slow", "ω_o (normalized)") == slow.omega_o_n


def test_printed_decimals_only_the_errata_misprints_fail(th):
    rows = th.paper_values()
    bad = {r["quantity"] for r in rows if r["print_ok"] is False}
    assert bad == {"γ4 / p", "p for γ4 = 2"}                   # 0.6973 and ~2.8 (errata)
    errata = th.errata_markdown()
    assert "0.6973" in errata and "3.10835" in errata
    html = th.values_table_html(rows)
    assert html.count("<tr class=") == len(rows)
    assert html.count("misprint</td>") == 2 and "twomass ≠ formula" not in html


def _tags(text):
    """Equation numbers of every \\tag{...}: '10–14' -> 10..14, '1, 2' -> 1, 2."""
    nums = []
    for tag in re.findall(r"\\tag\{([^}]*)\}", text):
        for part in tag.split(","):
            a, _, b = part.strip().partition("–")
            nums += list(range(int(a), int(b or a) + 1))
    return nums


def test_every_paper_equation_is_shown_once_with_its_number(th):
    nums = _tags("".join(body for _, body in th.SECTIONS))
    assert sorted(nums) == list(range(1, 44))


@pytest.mark.skipif(not PAPER.exists(), reason="the paper text is not here")
def test_cited_equation_numbers_exist_in_the_paper(th):
    paper = PAPER.read_text()
    # numbered equations end with "(n)$$" (or "(21),(22),(23)$$")
    printed = set()
    for m in re.finditer(r"((?:\(\d+\),?\s*)+)\$\$", paper):
        printed |= {int(n) for n in re.findall(r"\d+", m.group(1))}
    assert set(range(1, 44)) <= printed, sorted(set(range(1, 44)) - printed)
    # the key formulas sit under the numbers the tab gives them
    for n, snippet in ((9, r"K = \frac{H^2 - 1}{R_0}"), (36, r"\tau = \sqrt{25 + 10\sqrt{5}}"),
                       (39, r"B \omega_o^3 - A \omega_o^2 + \tau \omega_o - 1 = 0"),
                       (42, r"K_p = \frac{A}{B} - \omega_o"), (27, r"p = H_0^2 = 1 + R_0")):
        i = paper.index(snippet)
        assert f"({n})" in paper[i:i + 200], n
    # the table's equation references too
    for r in th.paper_values():
        for n in re.findall(r"\d+", r["eq"]):
            assert int(n) in printed
    # figures cited in the text exist
    for fig in set(re.findall(r"Figs?\. (\d+)", "".join(b for _, b in th.SECTIONS))):
        assert f"Fig.{fig} " in paper


def test_errata_are_read_from_docs_at_run_time(th, tmp_path):
    """The package's errata.md is docs/errata.md in the checkout (a symlink: an edit of
    docs/errata.md shows in the tab); the wheel's copy: tests/test_packaging.py."""
    docs = REPO_ROOT / "docs" / "errata.md"
    assert Path(str(th.ERRATA)).resolve() == docs
    assert th.errata_markdown() == docs.read_text(encoding="utf-8")
    f = tmp_path / "e.md"
    f.write_text("# Errata\n| a | b |\n|---|---|\n| 1 | 2 |\n", encoding="utf-8")
    assert th.errata_markdown(f).startswith("# Errata")
    missing = th.errata_markdown(tmp_path / "nope.md")
    assert "could not be read" in missing


def test_theory_panel_builds_with_the_errata_and_table(th):
    import panel as pn

    panel = th.theory_panel()
    assert isinstance(panel, pn.Column)
    objs = [o.object for o in panel.objects if isinstance(o.object, str)]
    joined = "\n".join(objs)
    assert "theory-values" in joined
    errata = (REPO_ROOT / "docs" / "errata.md").read_text(encoding="utf-8")
    first_row = next(ln for ln in errata.splitlines() if ln.startswith("| eq"))
    assert first_row in joined                                # rendered from the file
    math_panes = [o for o in panel.objects if isinstance(o, pn.pane.HTML)
                  and not isinstance(o, pn.pane.Markdown) and "<math" in o.object]
    assert len(math_panes) == len(th.SECTIONS)
    for pane, (_, body) in zip(math_panes, th.SECTIONS):    # every formula became MathML
        assert pane.object.count("<math ") == body.count("$$") // 2 + body.count(r"\(")
        assert "$$" not in pane.object and r"\(" not in pane.object and pane.disable_math


# -- browser ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def theory_server():
    """``panel serve tests/apps/theory_app.py`` on a free loopback port."""
    from conftest import serve_panel

    with serve_panel(THEORY_APP, "theory_app", prefix="twomass_theory_") as served:
        yield served


def _expected_math(th) -> int:
    bodies = [body for _, body in th.SECTIONS]
    return sum(b.count("$$") // 2 + b.count(r"\(") for b in bodies)


@pytest.mark.browser
def test_equations_render_offline_in_the_browser(th, theory_server, browser):
    base, log_path = theory_server
    host = urlparse(base).netloc
    ctx = browser.new_context(viewport={"width": 1300, "height": 900})
    ctx.set_default_timeout(TIMEOUT_MS)
    page = ctx.new_page()
    console, errors, urls, failed = [], [], [], []
    page.on("console", lambda m: console.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: urls.append(r.url))
    page.on("websocket", lambda ws: urls.append(ws.url))
    page.on("requestfailed", lambda r: failed.append(r.url))
    page.on("response", lambda r: failed.append(f"{r.status} {r.url}") if r.status >= 400 else None)
    try:
        t0 = time.monotonic()
        page.goto(base + "/theory_app")
        n = _expected_math(th)
        page.locator("math").nth(n - 1).wait_for(state="attached", timeout=TIMEOUT_MS)
        elapsed = time.monotonic() - t0
        print(f"\n{n} formulas rendered in {elapsed:.1f} s")
        assert page.locator("math").count() == n
        assert page.locator("math[display='block']").count() == sum(
            b.count("$$") // 2 for _, b in th.SECTIONS)
        assert page.locator(".tm-tag").count() == sum(b.count("\\tag{") for _, b in th.SECTIONS)
        # drawn as MathML by the browser: every formula has a box, a fraction is taller than a
        # line of text, nothing is left as TeX source
        boxes = page.locator("math").evaluate_all(
            "els => els.map(e => { const r = e.getBoundingClientRect(); return [r.width, r.height]; })")
        assert all(w > 0 and h > 0 for w, h in boxes), boxes
        frac = page.locator("math:has(mfrac)").first.bounding_box()
        text = page.get_by_text("Normalized with").first.bounding_box()
        assert frac["height"] > 1.5 * text["height"], (frac, text)
        assert page.locator("text=\\frac").count() == 0 and page.locator("text=$$").count() == 0
        # the values table and the errata are on the page
        page.locator("#theory-values").wait_for(state="attached")
        assert page.locator("#theory-values tbody tr").count() == len(th.paper_values())
        assert page.get_by_text("Generalizations found while checking").count() == 1
        # no math library is loaded: the browser draws MathML itself; nothing from elsewhere
        assert not any("mathjax" in urlparse(u).path for u in urls), urls
        hosts = {urlparse(u).netloc for u in urls if not u.startswith(("data:", "blob:"))}
        assert hosts == {host}, hosts
        assert console == [] and errors == [] and failed == [], (console, errors, failed)
        assert "Traceback" not in log_path.read_text(errors="replace")
        assert "extension was not loaded" not in log_path.read_text(errors="replace")
    finally:
        ctx.close()
