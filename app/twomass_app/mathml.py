"""TeX to MathML on the server: the Theory tab's equations drawn by the browser itself.

MathML Core is drawn natively by Chromium (109+), Firefox and Safari, so the page needs no
math library: no 1.8 MB MathJax bundle on every page load, and no typesetting of ~100
equations in the browser when the Theory tab opens. The conversion of each formula is
``latex2mathml``'s; this module adds the two constructs of the tab it does not handle, an
``aligned`` environment (rows on ``\\``, columns on ``&``) and an equation number ``\\tag{..}``
(shown at the right as "(n)").

Examples
--------
>>> html = display(r"K = \\frac{H^2 - 1}{R_0} \\tag{9}")
>>> html.startswith('<div class="tm-eq"><math') and html.endswith('<span class="tm-tag">(9)</span></div>')
True
>>> "<mfrac>" in html
True
"""
from __future__ import annotations

import functools
import re

from latex2mathml.converter import convert

_TAG = re.compile(r"\\tag\{([^{}]*)\}")
_ALIGNED = re.compile(r"\\begin\{aligned\}(.*?)\\end\{aligned\}", re.S)
_MATH = re.compile(r"^<math[^>]*>(.*)</math>$", re.S)
#: Display ``$$ .. $$`` and inline ``\( .. \)`` formulas in the Theory tab's HTML.
_FORMULA = re.compile(r"\$\$(.+?)\$\$|\\\((.+?)\\\)", re.S)
#: A backslash before a line break is TeX's control space (latex2mathml reads "\\" + newline
#: as an unknown command).
_CONTROL_SPACE = re.compile(r"(?<!\\)\\\n")
_NS = 'xmlns="http://www.w3.org/1998/Math/MathML"'


def _inner(tex: str) -> str:
    """The MathML of ``tex`` without its ``<math>`` element."""
    out = convert(tex.strip() or r"\,")
    m = _MATH.match(out)
    if m is None:
        raise ValueError(f"latex2mathml gave no <math> element for {tex!r}")
    return m.group(1)


def _aligned(body: str) -> str:
    """An ``aligned`` environment as an ``mtable``: right-aligned then left-aligned columns."""
    rows = []
    for row in re.split(r"\\\\", body):
        cells = row.split("&")
        tds = "".join(f'<mtd style="text-align: {"right" if k % 2 == 0 else "left"}">'
                      f"{_inner(c)}</mtd>" for k, c in enumerate(cells))
        rows.append(f"<mtr>{tds}</mtr>")
    return f'<mtable displaystyle="true" columnspacing="0">{"".join(rows)}</mtable>'


def _mathml(tex: str, block: bool) -> str:
    tex = _CONTROL_SPACE.sub(r"\\ ", tex)
    parts, last = [], 0
    for m in _ALIGNED.finditer(tex):
        if tex[last:m.start()].strip():
            parts.append(_inner(tex[last:m.start()]))
        parts.append(_aligned(m.group(1)))
        last = m.end()
    if tex[last:].strip() or not parts:
        parts.append(_inner(tex[last:]))
    kind = "block" if block else "inline"
    return f'<math {_NS} display="{kind}"><mrow>{"".join(parts)}</mrow></math>'


@functools.lru_cache(maxsize=512)
def display(tex: str) -> str:
    """A display formula: MathML in a ``div.tm-eq``, its ``\\tag`` as a right-aligned number.

    Parameters
    ----------
    tex : str
        TeX of one formula (``latex2mathml``'s subset, plus ``aligned`` and ``\\tag``).

    Returns
    -------
    str
        HTML.
    """
    tags = _TAG.findall(tex)
    body = _mathml(_TAG.sub("", tex), block=True)
    tag = "".join(f'<span class="tm-tag">({t})</span>' for t in tags)
    return f'<div class="tm-eq">{body}{tag}</div>'


@functools.lru_cache(maxsize=512)
def inline(tex: str) -> str:
    """An inline formula as MathML."""
    return _mathml(tex, block=False)


def render(html: str) -> str:
    """``html`` with every ``$$ .. $$`` (display) and ``\\( .. \\)`` (inline) formula as MathML."""
    return _FORMULA.sub(lambda m: display(m.group(1)) if m.group(1) is not None
                        else inline(m.group(2)), html)


#: Lays out a display formula and its number (in the pane's shadow root).
CSS = """
.tm-eq { display: flex; align-items: center; gap: 1em; margin: 0.5em 0; overflow-x: auto;
         max-width: 100%; }
.tm-eq math { flex: 1 1 auto; }
.tm-tag { flex: none; color: #444; }
math { font-size: 1.05em; }
"""
