"""The machine itself: motor – shaft – load and the observer's block diagram, animated.

Per observer a drawing (inline SVG, :func:`machine_svg`) of the two inertias as wheels seen
along the shaft, the shaft as a spring, and the loop of Figs. 6 and 11 around them
(T_M = a u + b d̂, d̂ = ω_o/(s + ω_o) (T_M − J_n s ω_M); a = K, b = 1 − K for the fast
observer, a = b = 1 for the slow one). One player above both observers (play / pause, a time
slider, a speed) moves a time cursor shared by the drawings and the speed and torque plots;
a tap on those plots moves it too.

The animation runs in the browser, from data sent once per result (:func:`frames`): the
player's models are not synchronised (Bokeh's ``syncable=False``), so neither a frame nor a
drag of its slider sends anything to the server, and nothing the server does depends on
them. :data:`MACHINE_JS` interpolates the frames at the cursor's time and moves the
drawing's parts (found by their ``data-part`` attribute in the page's shadow roots).

What is drawn (each wheel turns counter-clockwise for a positive speed):

- the motor wheel at θ_M = ∫ω_M dt, the load wheel at θ_L = θ_M − θ with the twist θ
  enlarged ``twist_scale`` times (:func:`.compute.twist_scale`; the caption says how much),
  a dashed spoke on the load wheel where a rigid shaft would hold it (θ_M) and the wedge
  between them: the twist;
- wheel areas in proportion to the real inertias J_M and J_L;
- the shaft dashed and grey while the twist is inside the backlash (|θ| ≤ b: no torque),
  the limiter red while |T_M| is at the torque limit.
"""
from __future__ import annotations

import html
import math

import numpy as np
import panel as pn
from bokeh.models import Button, ColumnDataSource, CustomJS, Div, Select, Slider, Span

from .compute import OBSERVERS
from .figures import COLORS
from .jobs import in_turns
from .layout import FOCUS_CSS, NARROW_PX, TOUCH_CSS

#: The columns of a machine's frames: time, motor angle, twist and what the readout shows.
FRAME_COLUMNS = ("t", "phi_M", "theta", "omega_M", "omega_L", "T_M", "T_s", "d_hat")
#: The columns of a machine's numbers (``compute.machine_data``).
INFO_COLUMNS = ("J_M", "J_L", "K_s", "c_s", "B_M", "B_L", "a", "b", "J_n", "omega_o",
                "backlash", "torque_limit", "ref_step", "twist_scale", "diverged_at")
#: Playback speeds: simulated seconds per second of the animation.
RATES = ("0.1", "0.25", "0.5", "1", "2", "5", "10")
#: The readout's quantities: (frame column, label, unit), in order.
READOUT = (("t", "t", "s"), ("omega_M", "ω_M", "rad/s"), ("omega_L", "ω_L", "rad/s"),
           ("theta", "twist θ", "rad"), ("T_s", "T_s", "N m"), ("T_M", "T_M", "N m"),
           ("d_hat", "d̂", "N m"))
#: The drawing's frame (SVG user units) and where the wheels turn.
VIEW_W, VIEW_H = 600, 345
MOTOR_X, LOAD_X, AXIS_Y = 80, 520, 80
#: The drawing's height on screen at most (px): on a wide screen it is centred, not enlarged.
MAX_PX = 360
#: Radius (user units) of the wheel of the larger inertia; the other's has the area ratio.
R_MAX = 62
#: Cursor colour (near-black: 15:1 on white) and dash.
CURSOR = {"line_color": "#1a1a1a", "line_width": 1.5, "line_dash": [4, 3], "line_alpha": 0.9}


def frames(time: dict) -> dict:
    """The animation's data of one observer, as float32 columns (:data:`FRAME_COLUMNS`).

    Parameters
    ----------
    time : dict of str -> 1-D array
        ``compute.Results.time[observer]`` (uniform t, ω_M, ω_L, T_M, T_s, d̂, θ).

    Returns
    -------
    dict of str -> numpy.ndarray
        The columns of ``time`` with ``phi_M``, the motor angle θ_M = ∫ω_M dt (rad) by the
        trapezoidal rule on the output grid (dt = t_end / (n − 1): its error is at most
        t_end dt² max|ω̈_M| / 12, far below a drawn pixel; the load angle is θ_M − θ).
    """
    t = np.asarray(time["t"], dtype=float)
    w = np.asarray(time["omega_M"], dtype=float)
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    cols = {**{c: time[c] for c in FRAME_COLUMNS if c != "phi_M"}, "phi_M": phi}
    return {c: np.asarray(cols[c], dtype=np.float32) for c in FRAME_COLUMNS}


def _num(v: float) -> str:
    return f"{v:.3g}".replace("-", "−")


def machine_caption(observer: str, info: dict) -> str:
    """What the drawing shows in numbers (HTML): the real plant, the observer's gains and
    the twist's scale."""
    i = info
    gains = (f"a = K = {_num(i['a'])}, b = 1 − K = {_num(i['b'])}, J_n = J_M0 = "
             f"{_num(i['J_n'])} kg m²" if observer == "fast" else
             f"a = b = 1 (full compensation), J_n = r J_M0 = {_num(i['J_n'])} kg m²"
             if observer == "slow" else
             "none fed back (a = 1, b = 0: d̂ is computed and shown only)"
             + ("; a notch on the torque reference at the nominal ω_r"
                if observer == "notch" else ""))
    limit = (f"±{_num(i['torque_limit'])} N m" if i["torque_limit"] >= 0 else "none")
    scale = i["twist_scale"]
    twist = "drawn to scale" if scale == 1 else f"drawn ×{scale:g}"
    losses = "".join(f", {label} = {_num(i[key])} N m s/rad"
                     for key, label in (("c_s", "c_s"), ("B_M", "B_M"), ("B_L", "B_L"))
                     if i.get(key, 0.0) > 0.0)
    return (f'<p class="tm-machine-caption" data-machine-caption="{observer}">'
            f"Real plant J_M = {_num(i['J_M'])}, J_L = {_num(i['J_L'])} kg m² (wheel areas), "
            f"K_s = {_num(i['K_s'])} N m/rad{losses}; backlash ±{_num(i['backlash'])} rad; torque "
            f"limit {limit}. Observer: {gains}, ω_o = {_num(i['omega_o'])} rad/s "
            f"(Figs. 6, 11). Twist {twist}.</p>")


def machine_svg(observer: str) -> str:
    """The drawing's markup (static; :data:`MACHINE_JS` moves its ``data-part`` elements).

    The two wheels, the spring and the loop: ω_ref → PI → × a → Σ → limiter → T_M → plant
    → ω_L; T_M and ω_M → observer → d̂ → × b → Σ; ω_M back to the PI (Figs. 6 and 11).
    """
    o = observer
    a, b = {"fast": ("× K", "× (1−K)"), "slow": ("× 1", "× 1")}.get(o, ("× 1", "× 0"))
    m, ld = COLORS["M"], COLORS["L"]
    name = {"fast": "fast observer (resonance ratio control)", "slow": "slow observer",
            "notch": "PI + notch (the limiter's input is notched)",
            "pi": "plain PI (no observer fed back)"}[o]

    def box(x, y, w, h, text, part="", sub=""):
        tag = f' data-part="{part}"' if part else ""
        lines = (f'<text x="{x + w / 2}" y="{y + h / 2 + (-3 if sub else 5)}" '
                 f'text-anchor="middle">{html.escape(text)}</text>')
        if sub:
            lines += (f'<text class="tm-sub" x="{x + w / 2}" y="{y + h / 2 + 13}" '
                      f'text-anchor="middle" font-size="11">{html.escape(sub)}</text>')
        return (f'<rect{tag} x="{x}" y="{y}" width="{w}" height="{h}" rx="4" fill="#fff" '
                f'stroke="#1a1a1a" stroke-width="1.5"/>{lines}')

    def arrow(points, label="", at=None, anchor="middle"):
        d = "M" + " L".join(f"{x},{y}" for x, y in points)
        out = (f'<path d="{d}" fill="none" stroke="#1a1a1a" stroke-width="1.4" '
               f'marker-end="url(#tm-arrow-{o})"/>')
        if label:
            lx, ly = at
            out += f'<text x="{lx}" y="{ly}" text-anchor="{anchor}">{html.escape(label)}</text>'
        return out

    spokes = "".join(f'<line x1="0" y1="0" x2="{math.cos(k * 2 * math.pi / 3):.4f}" '
                     f'y2="{math.sin(k * 2 * math.pi / 3):.4f}" '
                     f'vector-effect="non-scaling-stroke"/>' for k in range(3))

    def wheel(part, cx, color, label):
        return (f'<circle data-part="{part}-wheel" cx="{cx}" cy="{AXIS_Y}" r="{R_MAX}" '
                f'fill="{color}" fill-opacity="0.12" stroke="{color}" stroke-width="2"/>'
                f'<g data-part="{part}-spokes" transform="translate({cx},{AXIS_Y}) '
                f'scale({R_MAX})" stroke="{color}" stroke-width="3" '
                f'stroke-linecap="round">{spokes}'
                f'<circle cx="1" cy="0" r="0.09" fill="{color}" stroke="none"/></g>'
                f'<text x="{cx}" y="{AXIS_Y + R_MAX + 18}" text-anchor="middle">{label}</text>')

    return f"""<svg data-machine="{o}" viewBox="0 0 {VIEW_W} {VIEW_H}" width="100%"
 role="img" aria-label="Animated machine and block diagram of the {name}"
 style="display:block;max-width:100%;max-height:{MAX_PX}px;font-family:sans-serif;font-size:15px;
 fill:#1a1a1a">
<title>Motor, shaft and load of the {name}, and its block diagram</title>
<defs><marker id="tm-arrow-{o}" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7"
 markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#1a1a1a"/>
</marker></defs>
<path data-part="twist-wedge" d="" fill="{ld}" fill-opacity="0.25" stroke="none"/>
{wheel("motor", MOTOR_X, m, "motor J_M")}
{wheel("load", LOAD_X, ld, "load J_L")}
<g data-part="ghost" transform="translate({LOAD_X},{AXIS_Y}) scale({R_MAX})">
<line x1="0" y1="0" x2="1" y2="0" stroke="{m}" stroke-width="2" stroke-dasharray="5,4"
 vector-effect="non-scaling-stroke"/></g>
<path data-part="spring" d="" fill="none" stroke="#1a1a1a" stroke-width="3"
 stroke-linejoin="round"/>
<text data-part="spring-label" x="{(MOTOR_X + LOAD_X) / 2}" y="{AXIS_Y - 30}"
 text-anchor="middle">shaft K_s</text>
<text data-part="gap-label" x="{(MOTOR_X + LOAD_X) / 2}" y="{AXIS_Y + 40}" text-anchor="middle"
 font-size="13" visibility="hidden">in the backlash gap: T_s = 0</text>
<line x1="0" y1="182" x2="{VIEW_W}" y2="182" stroke="#bbb" stroke-width="1"/>
<text x="5" y="222">ω_ref</text>
{arrow([(60, 217), (78, 217)])}
{box(80, 199, 58, 36, "PI")}
{arrow([(138, 217), (173, 217)], "u", (155, 210))}
{box(175, 199, 72, 36, a, "a-box")}
{arrow([(247, 217), (274, 217)])}
<circle cx="288" cy="217" r="14" fill="#fff" stroke="#1a1a1a" stroke-width="1.5"/>
<text x="288" y="222" text-anchor="middle">Σ</text>
{arrow([(302, 217), (326, 217)])}
{box(328, 199, 70, 36, "limit", "limit-box")}
{arrow([(398, 217), (448, 217)], "T_M", (422, 210))}
{box(450, 193, 110, 48, "plant", sub="J_M, K_s, J_L")}
{arrow([(560, 205), (597, 205)], "ω_L", (580, 198))}
<path d="M560,229 L585,229 L585,333 L109,333 L109,237" fill="none" stroke="#1a1a1a"
 stroke-width="1.4" marker-end="url(#tm-arrow-{o})"/>
<text x="118" y="252" font-size="15">−</text>
<text x="200" y="328" text-anchor="middle" font-size="13">ω_M</text>
{arrow([(585, 300), (567, 300)])}
<circle cx="422" cy="217" r="3" fill="#1a1a1a"/><circle cx="585" cy="300" r="3" fill="#1a1a1a"/>
{arrow([(422, 217), (422, 279)])}
{box(335, 281, 230, 40, "observer", sub="d̂ = ω_o/(s+ω_o)·(T_M − J_n s ω_M)")}
{arrow([(335, 301), (288, 301), (288, 288)], "d̂", (312, 320))}
{box(248, 252, 80, 34, b, "b-box")}
{arrow([(288, 252), (288, 233)])}
<text x="296" y="248" font-size="13">+</text><text x="262" y="212" font-size="13">+</text>
</svg>"""


def readout_html(observer: str) -> str:
    """The values at the cursor (text the animation fills; read by tests and screen readers
    on demand: no live region, which would speak every frame)."""
    cells = "".join(f'<span class="tm-q"><b>{html.escape(label)}</b> '
                    f'<span data-q="{c}">–</span> {unit}</span>' for c, label, unit in READOUT)
    return (f'<div class="tm-readout" data-readout="{observer}">{cells}'
            f'<span class="tm-q" data-q="state"></span></div>')


_CSS = f"""
.tm-readout {{ font-size: var(--tm-note-font, 13px); font-variant-numeric: tabular-nums;
              display: flex; flex-wrap: wrap; column-gap: 12px; color: #1a1a1a; }}
.tm-q {{ white-space: nowrap; }}
.tm-q[data-q=state] {{ color: #a30000; font-weight: bold; }}
.tm-machine-caption {{ font-size: var(--tm-note-font, 12px); color: #333; margin: 2px 0; }}
@media (max-width: {NARROW_PX}px) {{
  svg text {{ font-size: 22px; }}
  svg .tm-sub {{ display: none; }}
}}
"""

#: The animation, in the browser. ``mode``: "draw" (the cursor moved or a result arrived: draw
#: every machine at slider.value), "play" (the button: play or pause), "tap" (a plot was
#: tapped: the cursor goes there), "data" (a result arrived: drawn once the whole message is
#: applied, the cursor inside the new time span).
MACHINE_JS = r"""
const R_MAX = $R_MAX, MX = $MX, LX = $LX, AY = $AY;
const st = slider.__tm || (slider.__tm = {playing: false, last: null, found: {}});
function deep(root, sel) {          // the first match in the page's shadow roots
  const hit = root.querySelector(sel);
  if (hit) return hit;
  for (const el of root.querySelectorAll('*')) {
    if (el.shadowRoot) { const h = deep(el.shadowRoot, sel); if (h) return h; }
  }
  return null;
}
function find(sel) {
  const el = st.found[sel];
  if (el && el.isConnected) return el;
  return (st.found[sel] = deep(document, sel));
}
function at(d, x) {                 // index and fraction of x in the uniform-or-not t column
  const t = d.t, n = t.length;
  if (n < 2 || !(x > t[0])) return [0, 0];
  if (x >= t[n - 1]) return [n - 2, 1];
  let lo = 0, hi = n - 1;
  while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (t[mid] <= x) lo = mid; else hi = mid; }
  return [lo, (x - t[lo]) / (t[lo + 1] - t[lo])];
}
function fmt(v) {
  if (!Number.isFinite(v)) return '\u2014';
  return (Math.abs(v) < 5e-5 ? 0 : v).toPrecision(4).replace('-', '\u2212');
}
function label(text) {              // the button's label; a focused button stays focused
  const host = find('.tm-play');      // (Bokeh renders the button anew on a new label)
  const focused = host && host.shadowRoot && host.shadowRoot.activeElement;
  button.label = text;
  if (focused) requestAnimationFrame(() => {
    const b = host.shadowRoot.querySelector('button');
    if (b) b.focus();
  });
}
function deg(rad) { return -rad * 180 / Math.PI; }      // SVG turns clockwise: y points down
function draw(k) {
  const svg = find('svg[data-machine=' + keys[k] + ']');
  const box = find('[data-readout=' + keys[k] + ']');
  const d = frames[k].data, inf = info[k].data;
  if (!svg || !d.t || d.t.length < 2 || !inf.J_M || !inf.J_M.length) return;
  const [i, f] = at(d, slider.value);
  const v = (c) => d[c][i] + f * (d[c][i + 1] - d[c][i]);
  const g = (c) => inf[c][0];
  const part = (p) => svg.querySelector('[data-part="' + p + '"]');
  const big = Math.max(g('J_M'), g('J_L'));
  const rM = R_MAX * Math.sqrt(g('J_M') / big), rL = R_MAX * Math.sqrt(g('J_L') / big);
  const phi = v('phi_M'), th = v('theta'), A = g('twist_scale'), b = g('backlash');
  const ok = Number.isFinite(phi) && Number.isFinite(th);
  const pL = phi - A * th;
  part('motor-wheel').setAttribute('r', rM);
  part('load-wheel').setAttribute('r', rL);
  if (ok) {
    part('motor-spokes').setAttribute('transform', `translate(${MX},${AY}) rotate(${deg(phi)}) scale(${rM})`);
    part('load-spokes').setAttribute('transform', `translate(${LX},${AY}) rotate(${deg(pL)}) scale(${rL})`);
    part('ghost').setAttribute('transform', `translate(${LX},${AY}) rotate(${deg(phi)}) scale(${rL})`);
    const r = 0.85 * rL, x1 = LX + r * Math.cos(phi), y1 = AY - r * Math.sin(phi);
    const x2 = LX + r * Math.cos(pL), y2 = AY - r * Math.sin(pL);
    const large = Math.abs(A * th) > Math.PI ? 1 : 0, sweep = th > 0 ? 1 : 0;
    part('twist-wedge').setAttribute('d', `M${LX},${AY} L${x1},${y1} A${r},${r} 0 ${large} ${sweep} ${x2},${y2} Z`);
  }
  const gap = ok && Math.abs(th) <= b && b > 0;
  const x0 = MX + rM + 4, x1 = LX - rL - 4, n = 12, h = 10;
  let path = `M${x0},${AY}`;
  for (let j = 1; j < n; j++) path += ` L${x0 + (x1 - x0) * j / n},${AY + (j % 2 ? -h : h)}`;
  path += ` L${x1},${AY}`;
  const spring = part('spring');
  spring.setAttribute('d', path);
  spring.setAttribute('stroke', gap ? '#767676' : '#1a1a1a');
  spring.setAttribute('stroke-dasharray', gap ? '6,5' : 'none');
  part('gap-label').setAttribute('visibility', gap ? 'visible' : 'hidden');
  const lim = g('torque_limit'), TM = v('T_M');
  const sat = lim >= 0 && Number.isFinite(TM) && Math.abs(TM) >= lim * (1 - 1e-6);
  part('limit-box').setAttribute('stroke', sat ? '#c00000' : '#1a1a1a');
  part('limit-box').setAttribute('stroke-width', sat ? 4 : 1.5);
  if (box) {
    for (const el of box.querySelectorAll('[data-q]')) {
      const q = el.getAttribute('data-q');
      if (q === 'state') {
        const when = g('diverged_at');
        el.textContent = !ok ? 'the run diverged' + (when >= 0 ? ' at t = ' + when.toFixed(2)
                                                      + ' s: nothing to draw from there' : '')
                             : [gap ? 'shaft in the backlash gap' : '',
                                sat ? 'torque at its limit' : ''].filter(Boolean).join('; ');
      } else {
        el.textContent = q === 't' ? slider.value.toFixed(2) : fmt(v(q));
      }
    }
  }
}
function drawAll() {
  for (const s of spans) s.location = slider.value;
  for (let k = 0; k < keys.length; k++) draw(k);
}
function tick(now) {
  if (!st.playing) return;
  const dt = st.last == null ? 0 : (now - st.last) / 1000;
  st.last = now;
  let x = slider.value + dt * parseFloat(rate.value);
  if (x >= slider.end) { x = slider.end; st.playing = false; label('\u25B6 Play'); }
  slider.value = x;
  if (st.playing) requestAnimationFrame(tick);
}
if (mode === 'play') {
  st.playing = !st.playing;
  label(st.playing ? '\u275A\u275A Pause' : '\u25B6 Play');
  if (st.playing) {
    if (slider.value >= slider.end) slider.value = slider.start;
    st.last = null;
    requestAnimationFrame(tick);
  }
} else if (mode === 'tap') {
  slider.value = Math.min(Math.max(cb_obj.x, slider.start), slider.end);
} else if (mode === 'data') {         // a result: drawn once its drawing is in the page
  let tries = 0;
  const again = () => {
    if (slider.value > slider.end) { slider.value = slider.end; return; }
    drawAll();
    const missing = keys.some((k) => !find('svg[data-machine=' + k + ']'));
    if (missing && ++tries < 120) requestAnimationFrame(again);
  };
  requestAnimationFrame(again);
} else {
  drawAll();
}
""".replace("$R_MAX", str(R_MAX)).replace("$MX", str(MOTOR_X)).replace(
    "$LX", str(LOAD_X)).replace("$AY", str(AXIS_Y))


class Machine:
    """One observer's drawing: its markup, frames, numbers and caption.

    Sources are named ``machine_frames_<observer>`` and ``machine_info_<observer>`` (tests
    find them).
    """

    def __init__(self, observer: str):
        o = self.observer = observer
        self.frames = ColumnDataSource(name=f"machine_frames_{o}",
                                       data={c: [] for c in FRAME_COLUMNS})
        self.info = ColumnDataSource(name=f"machine_info_{o}",
                                     data={c: [] for c in INFO_COLUMNS})
        self.drawing = pn.pane.HTML(machine_svg(o) + readout_html(o), disable_math=True,
                                    sizing_mode="stretch_width", margin=(0, 5),
                                    stylesheets=[_CSS], name=f"machine_{o}")
        self.caption = pn.pane.HTML("", disable_math=True, sizing_mode="stretch_width",
                                    margin=(0, 5), stylesheets=[_CSS])
        # the sources travel in the page as a hidden model's tags
        self.carrier = pn.pane.Bokeh(Div(text="", visible=False, tags=[self.frames, self.info]),
                                     visible=False, margin=0)
        self.layout = pn.Column(self.drawing, self.caption, self.carrier,
                                sizing_mode="stretch_width")

    def update(self, res) -> None:
        """Send a result's frames and numbers (call inside ``pn.io.hold()``)."""
        o = self.observer
        self.frames.data = frames(res.time[o])
        info = res.machine[o]
        self.info.data = {c: [info[c]] for c in INFO_COLUMNS}
        self.caption.object = machine_caption(o, info)
        self.on_data()

    def on_data(self) -> None:
        """Called after each update (the player asks the page to draw)."""


class Player:
    """Play / pause, the time slider and the speed, shared by every machine, and the cursor
    they move on the speed and torque plots. Nothing here is synchronised with the server.

    Parameters
    ----------
    machines : dict
        Observer -> its :class:`Machine`.
    figures : dict
        Observer -> its :class:`~.figures.ObserverFigures` (the cursor goes on its speed and
        torque plots).
    doc : bokeh.document.Document, optional
        The page's document in a server session.
    """

    def __init__(self, machines: dict, figures: dict, doc=None):
        self.machines = machines
        self.button = Button(label="\u25B6 Play", width=110, syncable=False,
                             name="machine_play", css_classes=["tm-play"],
                             stylesheets=[TOUCH_CSS, FOCUS_CSS])
        self.slider = Slider(start=0.0, end=1.0, value=0.0, step=0.01, title="time cursor t (s)",
                             format="0[.]00", syncable=False, name="machine_time",
                             sizing_mode="stretch_width", min_width=100,
                             stylesheets=[TOUCH_CSS, FOCUS_CSS])
        self.rate = Select(title="speed (× real)", value="1", options=list(RATES),
                           width=110, syncable=False, name="machine_rate",
                           stylesheets=[TOUCH_CSS, FOCUS_CSS])
        self.spans = []
        for o, figs in figures.items():
            for kind, fig in (("speed", figs.speed), ("torque", figs.torque)):
                span = Span(location=0.0, dimension="height", syncable=False,
                            name=f"time_cursor_{o}_{kind}", **CURSOR)
                fig.add_layout(span)
                self.spans.append(span)
        keys = list(machines)
        args = dict(slider=self.slider, button=self.button, rate=self.rate, spans=self.spans,
                    keys=keys, frames=[machines[k].frames for k in keys],
                    info=[machines[k].info for k in keys])

        def js(mode):
            return CustomJS(args={**args, "mode": mode}, code=MACHINE_JS)

        self.slider.js_on_change("value", js("draw"))
        self.slider.js_on_change("tags", js("data"))
        self.button.js_on_click(js("play"))
        tap = js("tap")
        for figs in figures.values():
            for fig in (figs.speed, figs.torque):
                for event in ("tap", "doubletap"):    # (a quick second tap is a double)
                    fig.js_on_event(event, tap)
        self.widgets = [self.button, self.slider, self.rate]
        self.doc = doc
        self.asks = 0                   # times the page was asked to draw the machines
        self._asking = False
        for m in machines.values():
            m.on_data = self.redraw
        if doc is not None and doc.session_context is not None:
            doc.js_on_event("document_ready", js("data"))     # the page's first drawing

    def update(self, res) -> None:
        """A new result's time span (the cursor stays where it is, inside it); the page is
        asked to draw the machines again (:meth:`redraw`)."""
        end = float(res.time[OBSERVERS[0]]["t"][-1])
        self.slider.update(end=end, step=end / 1000)
        self.redraw()

    def redraw(self) -> None:
        """Ask the page to draw the machines: the slider's ``tags`` (a count) change in a turn
        of their own after this one (:func:`.jobs.in_turns`). By then the page has the models
        this turn may add (the drawing of a machine just shown), whose arrival no callback of
        the page sees; a page that gets them in its first document draws on
        ``document_ready``."""
        if self._asking:
            return
        self._asking = True

        def ask():
            self._asking = False
            self.asks += 1
            self.slider.tags = [self.asks]

        in_turns(self.doc, [ask])
