"""The Tune tab (guided and automatic tuning) and the Analysis tab (stability, Table 1,
direction sweep) of one session.

Guided mode walks a person through the paper's steps: Kd locked at 0 while Kp is
raised to the rise-time target, then Kd raised to damp the overshoot, then repeat;
each change is reported in the words of Table 1. Automatic mode runs
:func:`sim.tuning.tune` on its own worker with a progress bar and offers the result
to accept into the sliders or discard. The analysis is recomputed on its own worker
once the settings have rested, so it never slows a slider drag.
"""

from __future__ import annotations

import html
import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from sim.config import Config, with_gains
from sim.errors import OmnitunerError
from sim.linear import MAP_RANGE, analyze, stability_map
from sim.simulate import SimResult, simulate_batch
from sim.tuning import KD_MAX, Specs, TuneResult, describe_change, direction_sweep, sweep, tune

from .images import polar_image, stability_image
from .worker import LatestWins

if TYPE_CHECKING:  # pragma: no cover
    from .session import TuningSession

AXES_OF = {"position": ("x", "y"), "heading": ("theta",)}
ANALYSIS_DELAY = 1.0  # [s] settings at rest before the analysis reruns
MAPPING_COLORS = {"projection": (31, 119, 180), "decoupled": (255, 127, 14),
                  "compensated": (44, 160, 44)}


def loop_metrics(result: SimResult, loop: str) -> dict[str, Any]:
    """Worst metrics over the axes of ``loop`` that have a step in ``result``."""
    ms = [result.metrics[a] for a in AXES_OF[loop] if result.metrics[a].status != "no step"]
    if not ms:
        return {"rise_time": None, "overshoot_pct": None, "settling_time": None,
                "stable": result.stable}

    def worst(key: str):
        vals = [getattr(m, key) for m in ms]
        return None if any(v is None for v in vals) else max(vals)

    return {"rise_time": worst("rise_time"), "overshoot_pct": worst("overshoot_pct"),
            "settling_time": worst("settling_time"), "stable": result.stable}


@dataclass
class Guide:
    loops: tuple[str, ...]
    index: int = 0
    phase: str = "kp"
    round: int = 1

    @property
    def loop(self) -> str:
        return self.loops[self.index]


class TunePanel:
    def __init__(self, gui, session: TuningSession) -> None:
        self.s = session
        self.guide: Guide | None = None
        self.log: list[str] = []
        self._last: tuple[float, float, dict] | None = None  # kp, kd, metrics of the loop
        self.proposal: TuneResult | None = None
        with gui.add_folder("Specs"):
            self.rise = gui.add_number("Rise time target [s]", 0.4, min=0.02, max=5.0,
                                       step=0.01)
            self.over = gui.add_number("Overshoot ceiling [%]", 10.0, min=0.1, max=100.0,
                                       step=0.1)
            self.settle = gui.add_number("Settling target [s] (0: none)", 0.0, min=0.0,
                                         max=20.0, step=0.05)
            self.loop = gui.add_dropdown("Loop", ("position", "heading", "both"),
                                         initial_value="position")
        with gui.add_folder("Guided (the paper's procedure)"):
            self.g_buttons = gui.add_button_group("Guide", ("Start", "Next step", "Repeat",
                                                            "Stop"))
            self.g_status = gui.add_html(self._status_html("Press Start: Kd is set to 0 and "
                                                           "locked while you raise Kp."))
            self.g_log = gui.add_html("")
        with gui.add_folder("Automatic"):
            self.a_run = gui.add_button("Run automatic tuning", icon=viser.Icon.PLAYER_PLAY)
            self.a_progress = gui.add_progress_bar(0.0, animated=False)
            self.a_status = gui.add_html("")
            self.a_choice = gui.add_button_group("Result", ("Accept", "Discard"),
                                                 visible=False)
            self.a_table = gui.add_html("")
        self.rise.on_update(lambda _e: self._specs_changed())
        self.over.on_update(lambda _e: self._specs_changed())
        self.settle.on_update(lambda _e: self._specs_changed())
        self.g_buttons.on_click(lambda e: self._guide_action(e.target.value))
        self.a_run.on_click(lambda _e: self._run_auto())
        self.a_choice.on_click(lambda e: self._auto_choice(e.target.value))
        self.worker = LatestWins(self._tune, self._tuned, self._tune_failed,
                                 name=f"tuner-{session.client.client_id}")
        self.locked: str | None = None  # the loop whose Kd is held at 0
        for loop in ("position", "heading"):
            self._kd_handle(loop).on_update(lambda _e, loop=loop: self._hold_lock(loop))

    def _hold_lock(self, loop: str) -> None:
        """The slider is disabled, but its number box is not: hold the lock there too."""
        handle = self._kd_handle(loop)
        if self.locked == loop and float(handle.value) != 0.0:
            self.log.append("Kd stays at 0 during the Kp step (the paper's procedure): press "
                            "Next step to tune Kd.")
            self._last = None  # the held Kd is no change to report
            handle.value = 0.0

    # -- specs and spec lines ------------------------------------------------------------
    def specs(self) -> Specs:
        settle = float(self.settle.value)
        return Specs(float(self.rise.value), float(self.over.value),
                     settle if settle > 0 else None)

    def spec_lines(self, config: Config, axis: str) -> tuple[float, float] | None:
        """(90 % rise level, overshoot ceiling) for an axis of the guided loop."""
        if self.guide is None or axis not in AXES_OF[self.guide.loop]:
            return None
        j = ("x", "y", "theta").index(axis)
        y0, r = config.step.start[j], config.step.target[j]
        if axis == "theta":
            r = y0 + math.atan2(math.sin(r - y0), math.cos(r - y0))
        if abs(r - y0) < 1e-9:
            return None
        try:
            ceiling = self.specs().overshoot_pct
        except OmnitunerError:
            return None
        return (y0 + 0.9 * (r - y0), r + ceiling / 100.0 * (r - y0))

    def _specs_changed(self) -> None:
        if self.s.current is not None:
            self.s.refresh()

    @staticmethod
    def _status_html(text: str, ok: bool | None = None) -> str:
        color = {None: "#333", True: "#1e6b34", False: "#8a4b00"}[ok]
        return (f'<div id="ot-guide-status" style="font-size:0.85em;color:{color}">'
                f"{html.escape(text)}</div>")

    # -- guided ------------------------------------------------------------------------
    def _kd_handle(self, loop: str):
        c = self.s.controller
        return c.kd if loop == "position" else c.kd_h

    def _unlock_all(self) -> None:
        self.locked = None
        for loop in ("position", "heading"):
            self._kd_handle(loop).disabled = False

    def _guide_action(self, which: str) -> None:
        g = self.guide
        if which == "Start":
            loop = str(self.loop.value)
            self.guide = Guide(("position", "heading") if loop == "both" else (loop,))
            self.log = []
            self._enter_kp()
        elif g is None:
            self.g_status.content = self._status_html("Press Start first.")
            return
        elif which == "Next step":
            if g.phase == "kp":
                g.phase = "kd"
                self._kd_handle(g.loop).disabled = False
                self.locked = None
            elif g.index + 1 < len(g.loops):
                g.index, g.phase, g.round = g.index + 1, "kp", 1
                self._enter_kp()
            else:
                self.g_status.content = self._status_html(
                    "Done. Press Repeat for another round, or Stop.", True)
                return
        elif which == "Repeat":
            g.phase, g.round = "kp", g.round + 1
        elif which == "Stop":
            self.guide = None
            self._unlock_all()
            self.g_status.content = self._status_html("Guided mode off.")
            self.s.refresh()
            return
        self._last = None
        self.s.refresh()
        if self.s.current is not None:
            self.on_result(self.s.current.result)

    def _enter_kp(self) -> None:
        g = self.guide
        self._unlock_all()
        kd = self._kd_handle(g.loop)
        if g.round == 1:
            self.s.set_gains(g.loop, kd=0.0)  # the paper: derivative action removed
            kd.disabled = True
            self.locked = g.loop

    def on_result(self, result: SimResult) -> None:
        """Called with every new result: the guided mode's report and instruction."""
        g = self.guide
        if g is None:
            return
        gains = getattr(result.config.controller, g.loop)
        m = loop_metrics(result, g.loop)
        if self._last is not None:
            kp0, kd0, m0 = self._last
            if gains.kp != kp0:
                self.log.append(describe_change("Kp", kp0, gains.kp, m0, m))
            elif gains.kd != kd0:
                self.log.append(describe_change("Kd", kd0, gains.kd, m0, m))
        self._last = (gains.kp, gains.kd, m)
        cfg = result.config
        d = (math.hypot(cfg.step.target[0] - cfg.step.start[0],
                        cfg.step.target[1] - cfg.step.start[1]) if g.loop == "position" else
             abs(math.atan2(math.sin(cfg.step.target[2] - cfg.step.start[2]),
                            math.cos(cfg.step.target[2] - cfg.step.start[2]))))
        saturating = gains.kp * d > gains.limit
        self.log = self.log[-8:]
        self.g_log.content = "".join(
            f'<div class="ot-guide-line" style="font-size:0.8em">{html.escape(x)}</div>'
            for x in self.log)
        try:
            specs = self.specs()
        except OmnitunerError as exc:
            self.g_status.content = self._status_html(str(exc), False)
            return
        rise, over = m["rise_time"], m["overshoot_pct"]
        now = (f"Now: rise {'–' if rise is None else f'{rise:.3g} s'}, overshoot "
               f"{'–' if over is None else f'{over:.3g} %'}.")
        head = f"{g.loop.capitalize()} loop, round {g.round} · "
        if g.phase == "kp":
            lock = " (Kd locked at 0)" if g.round == 1 else ""
            met = rise is not None and rise <= specs.rise_time and m["stable"]
            text = (head + f"Step 1{lock}: raise Kp until the rise time ≤ "
                    f"{specs.rise_time:g} s. {now} "
                    + ("Target met: press Next step to damp the overshoot with Kd."
                       if met else "Raise Kp." if m["stable"] else
                       "Unstable: lower Kp."))
        else:
            met = over is not None and over <= specs.overshoot_pct and m["stable"]
            rise_ok = rise is not None and rise <= specs.rise_time
            text = (head + f"Step 2: raise Kd until the overshoot ≤ {specs.overshoot_pct:g} %. "
                    f"{now} " + (("Both specs met: Next step, or Stop." if rise_ok else
                                  "Overshoot met, but Kd slowed the rise: press Repeat to "
                                  "raise Kp again.") if met else "Raise Kd."))
        if saturating:
            text += (f" Note: Kp·e = {gains.kp * d:.3g} V saturates the {gains.limit:g} V "
                     "limiter at the start; Table 1 describes steps that stay linear.")
        self.g_status.content = self._status_html(text, met)

    # -- automatic ---------------------------------------------------------------------
    def _run_auto(self) -> None:
        try:
            config, specs = self.s.build_config(), self.specs()
        except OmnitunerError as exc:
            self.a_status.content = self._status_html(str(exc), False)
            return
        self.a_progress.value = 0.0
        self.a_progress.animated = True
        self.a_choice.visible = False
        self.a_status.content = self._status_html("Tuning…")
        self.worker.submit((config, specs, str(self.loop.value)))

    def _tune(self, request) -> tuple[TuneResult, list]:
        config, specs, loop = request

        def progress(frac: float, text: str) -> None:
            self.a_progress.value = round(100.0 * frac, 1)

        result = tune(config, specs, loop, progress)
        # ghosts: the gains at the end of each phase, on the dashboard's own step
        ends: list[tuple[str, float, float]] = []
        for t in result.trials:
            if ends and ends[-1][0] == f"{t.loop}/{t.round}/{t.phase}":
                ends[-1] = (ends[-1][0], t.kp, t.kd)
            else:
                ends.append((f"{t.loop}/{t.round}/{t.phase}", t.kp, t.kd))
        ghosts = []
        if ends:
            base = config.controller
            cur = {"position": (base.position.kp, base.position.kd),
                   "heading": (base.heading.kp, base.heading.kd)}
            cols: dict[str, list[float]] = {k: [] for k in ("position.kp", "position.kd",
                                                            "heading.kp", "heading.kd")}
            for key, kp, kd in ends:
                cur[key.split("/")[0]] = (kp, kd)
                for loop_name in ("position", "heading"):
                    cols[f"{loop_name}.kp"].append(cur[loop_name][0])
                    cols[f"{loop_name}.kd"].append(cur[loop_name][1])
            gains = {k: np.array(v) for k, v in cols.items()}
            batch = simulate_batch(config, gains)
            ghosts = [(batch.t, batch.pose[i]) for i in range(len(batch))][-8:]
        return result, ghosts

    def _tuned(self, request, out) -> None:
        result, ghosts = out
        self.proposal = result
        self.a_progress.value = 100.0
        self.a_progress.animated = False
        lines = [f"{loop}: Kp {kp:.4g}, Kd {kd:.4g} "
                 f"({'met' if result.loop_met[loop] else 'not met'})"
                 for loop, (kp, kd) in result.gains.items()]
        self.a_status.content = self._status_html(
            f"{'Specs met' if result.met else 'Specs NOT met (best trial shown)'} after "
            f"{len(result.trials)} trials. " + "; ".join(lines), result.met)
        self.a_choice.visible = True
        self.a_table.content = trials_table(result)
        self.s.set_ghosts(ghosts)

    def _tune_failed(self, request, exc: BaseException) -> None:
        self.a_progress.animated = False
        self.a_status.content = self._status_html(f"tuning failed: {exc}", False)

    def _auto_choice(self, which: str) -> None:
        if which == "Accept" and self.proposal is not None:
            gains = self.proposal.gains
            self.s.apply_gains(gains)
            self.a_status.content = self._status_html("Accepted into the sliders.", True)
        else:
            self.a_status.content = self._status_html("Discarded.")
        self.proposal = None
        self.a_choice.visible = False
        self.a_table.content = ""
        self.s.set_ghosts([])

    def close(self) -> None:
        self.worker.close()


def trials_table(result: TuneResult) -> str:
    rows = []
    for i, t in enumerate(result.trials):
        m = t.metrics

        def f(v, unit=""):
            return "–" if v is None else f"{v:.3g}{unit}"

        rows.append(f"<tr><td>{i + 1}</td><td>{t.loop}</td><td>{t.round}</td>"
                    f"<td>{t.phase}</td><td>{t.kp:.4g}</td><td>{t.kd:.4g}</td>"
                    f"<td>{f(m['rise_time'])}</td><td>{f(m['overshoot_pct'])}</td>"
                    f"<td>{html.escape(m['status'])}</td></tr>")
    return ('<div style="max-height:220px;overflow:auto"><table class="ot-metrics" '
            'id="ot-trials"><thead><tr><th>#</th><th>loop</th><th>round</th><th>step</th>'
            "<th>Kp</th><th>Kd</th><th>rise [s]</th><th>overshoot [%]</th><th>status</th>"
            f"</tr></thead><tbody>{''.join(rows)}</tbody></table></div>")


class AnalysisPanel:
    """Stability (poles, margins, Kp-Kd map), Table 1 measured, direction sweep."""

    def __init__(self, gui, session: TuningSession) -> None:
        self.s = session
        self._timer: threading.Timer | None = None
        self.loop = gui.add_dropdown("Loop analysed", ("position", "heading"),
                                     initial_value="position")
        self.summary = gui.add_html("<div id='ot-analysis'>…</div>")
        with gui.add_folder("Kp–Kd stability map"):
            self.map_image = gui.add_image(np.full((300, 300, 3), 255, np.uint8),
                                           format="png")
            self.map_note = gui.add_markdown("")
        with gui.add_folder("Table 1, measured"):
            empty = (np.array([0.0, 1.0]), np.array([0.0, 0.0]), np.array([0.0, 0.0]),
                     np.array([0.0, 0.0]))
            self.kp_plot = gui.add_uplot(empty, self._sweep_series("Kp"),
                                         title="against Kp (Kd = 0)", scales=self._scales(),
                                         axes=self._axes("Kp"), aspect=2.2)
            self.kd_plot = gui.add_uplot(empty, self._sweep_series("Kd"),
                                         title="against Kd (current Kp)", scales=self._scales(),
                                         axes=self._axes("Kd"), aspect=2.2)
            self.sweep_note = gui.add_markdown("")
        with gui.add_folder("Direction of travel"):
            self.polar = gui.add_image(np.full((300, 300, 3), 255, np.uint8), format="png")
            self.polar_note = gui.add_markdown("")
        self.loop.on_update(lambda _e: self.schedule(0.0))
        self.worker = LatestWins(self._compute, self._show, self._failed,
                                 name=f"analysis-{session.client.client_id}")

    @staticmethod
    def _scales() -> dict:
        return {"x": {"time": False}, "s": {"auto": True}, "%": {"auto": True}}

    @staticmethod
    def _axes(gain: str) -> tuple:
        return ({"label": gain}, {"scale": "s", "label": "rise [s]"},
                {"scale": "%", "side": 1, "label": "overshoot [%]", "grid": {"show": False}})

    @staticmethod
    def _sweep_series(gain: str, unstable: tuple[int, ...] = ()) -> tuple:
        return ({"label": gain},
                {"label": "rise [s]", "scale": "s", "stroke": "#1f77b4", "width": 2,
                 "points": {"show": False}},
                {"label": "overshoot [%]", "scale": "%", "stroke": "#ff7f0e", "width": 2,
                 "points": {"show": False}},
                {"label": "unstable", "scale": "%", "stroke": "#d62728", "width": 0,
                 "points": {"show": True, "size": 7, "fill": "#d62728", "stroke": "#d62728",
                            "filter": unstable}})

    def schedule(self, delay: float = ANALYSIS_DELAY) -> None:
        """Rerun the analysis once the settings have rested ``delay`` seconds."""
        if self._timer is not None:
            self._timer.cancel()
        self._timer = threading.Timer(delay, self._fire)
        self._timer.daemon = True
        self._timer.start()

    def _fire(self) -> None:
        try:
            config = self.s.build_config()
        except OmnitunerError:
            return
        self.worker.submit((config, str(self.loop.value)))

    def _compute(self, request) -> dict[str, Any]:
        config, loop = request
        pool = getattr(self.s, "offload", None)
        return pool.run(compute_analysis, config, loop) if pool is not None \
            else compute_analysis(config, loop)

    def _show(self, request, out: dict[str, Any]) -> None:
        if self.s.closed:
            return
        a, config, loop = out["analysis"], out["config"], out["loop"]
        kp_max, kd_max = out["range"]
        g = getattr(config.controller, loop)
        img = stability_image(out["map"].radius, (g.kp, g.kd), kp_max, kd_max, out["samples"])
        m = a.to_dict()["margins"]
        dominant = [i for i in range(len(a.poles)) if abs(a.poles[i]) > 1e-6][:6]
        pole_rows = "".join(
            f"<tr><td>{a.poles[i].real:+.4f} {a.poles[i].imag:+.4f}j</td>"
            f"<td>{abs(a.poles[i]):.4f}</td><td>{a.damping[i]:.3f}</td>"
            f"<td>{a.natural_freq[i]:.3g}</td></tr>" for i in dominant)
        verdict = "stable" if a.stable else "UNSTABLE"

        def num(v, unit):
            return "–" if v is None else f"{v:.3g} {unit}"

        summary = (
            f'<div id="ot-analysis" data-stable="{str(a.stable).lower()}" '
            f'style="font-size:0.85em">Linearized at θ = {config.step.target[2]:.3g} rad, '
            f"sampled at {config.controller.rate_hz:g} Hz (ZOH): <b>{verdict}</b>, spectral "
            f"radius {a.spectral_radius:.4f}. Position loop (broken at world-x F): gain "
            f"margin {num(m['gain_margin_db'], 'dB')}, phase margin "
            f"{num(m['phase_margin_deg'], '°')} at {num(m['gain_crossover_rad_s'], 'rad/s')}."
            '<table class="ot-metrics"><thead><tr><th>pole z</th><th>|z|</th><th>ζ</th>'
            f"<th>ωn [rad/s]</th></tr></thead><tbody>{pole_rows}</tbody></table></div>")
        kps, kds = out["kp_sweep"], out["kd_sweep"]
        dirs = out["dirs"]
        r_max = max(float(np.nanmax(d.overshoot_pct)) for d in dirs.values()) * 1.1 or 1.0
        polar = polar_image([(d.directions_deg, d.overshoot_pct, MAPPING_COLORS[mp])
                             for mp, d in dirs.items()], r_max)
        worst = "; ".join(
            f"{mp}: worst {d.directions_deg[d.worst_index]:.0f}° "
            f"({d.overshoot_pct[d.worst_index]:.3g} %), spread {d.spread_pct:.3g} points"
            for mp, d in dirs.items())
        with self.s.client.atomic():
            self.summary.content = summary
            self.map_image.image = img
            self.map_note.content = (
                f"{loop} loop: Kp 0–{kp_max:g} to the right, Kd 0–{kd_max:g} upwards; green "
                "stable (darker = better damped), red unstable; ✚ the current gains. Dots: "
                f"the nonlinear simulation's verdict (white stable, black unstable), agreeing "
                f"with the linear map at **{out['agree']}/10** sampled gains.")
            _set_sweep(self.kp_plot, kps, "Kp")
            _set_sweep(self.kd_plot, kds, "Kd")
            self.sweep_note.content = (
                f"{loop} step, {config.plant.model if config.plant.model != 'pymunk' else 'exact'}"
                " model. Red: unstable (values held from the last stable gain).")
            self.polar.image = polar
            self.polar_note.content = (
                "Overshoot along the direction of travel for steps of "
                f"{_step_length(config):.2g} m (0° = +x, 90° = +y; outer ring "
                f"{r_max:.3g} %). Blue projection, orange decoupled, green compensated. "
                + worst)

    def _failed(self, request, exc: BaseException) -> None:
        self.summary.content = (f"<div id='ot-analysis' style='color:#a4161a'>analysis "
                                f"failed: {html.escape(str(exc))}</div>")

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self.worker.close()


def compute_analysis(config: Config, loop: str) -> dict[str, Any]:
    """Everything the Analysis tab shows (picklable: it may run in another process)."""
    a = analyze(config)
    smap = stability_map(config, loop, n=60)
    kp_max, kd_max = MAP_RANGE[loop]
    # nonlinear verdicts at sampled gains (small step: the linear regime)
    rng = np.random.default_rng(0)
    ii = rng.integers(0, 60, 10)
    jj = rng.integers(0, 60, 10)
    kps, kds = smap.kp[jj], smap.kd[ii]
    small = _small_step(config, loop)
    batch = simulate_batch(small, {f"{loop}.kp": kps, f"{loop}.kd": kds})
    samples = [(float(kps[k]), float(kds[k]), bool(batch.stable[k])) for k in range(10)]
    agree = sum(bool(batch.stable[k]) == bool(smap.stable[ii[k], jj[k]]) for k in range(10))
    g = getattr(config.controller, loop)
    kp_sweep = sweep(with_gains(config, loop, g.kp, 0.0), loop, "kp",
                     np.linspace(kp_max / 40, kp_max, 40))
    kd_sweep = sweep(config, loop, "kd", np.linspace(0.0, min(KD_MAX[loop], kd_max), 40))
    dirs = {mp: direction_sweep(config, 24, mapping=mp)
            for mp in ("projection", "decoupled", "compensated")}
    return {"config": config, "loop": loop, "analysis": a, "map": smap,
            "samples": samples, "agree": agree, "kp_sweep": kp_sweep,
            "kd_sweep": kd_sweep, "dirs": dirs, "range": (kp_max, kd_max)}



def _step_length(config: Config) -> float:
    s, t = config.step.start, config.step.target
    return math.hypot(t[0] - s[0], t[1] - s[1]) or 0.5


def _small_step(config: Config, loop: str) -> Config:
    from dataclasses import replace

    sx, sy, st = config.step.start
    target = (sx + 0.02, sy + 0.01, st) if loop == "position" else (sx, sy, st + 0.05)
    return replace(config, step=replace(config.step, target=target,
                                        duration=max(config.step.duration, 4.0)))


def _set_sweep(handle, s, gain: str) -> None:
    def held(a: np.ndarray) -> np.ndarray:
        out = a.copy()
        last = 0.0
        for i, v in enumerate(out):
            if np.isfinite(v):
                last = v
            else:
                out[i] = last
        return out

    unstable = tuple(int(i) for i in np.nonzero(~s.stable)[0])
    over = held(s.overshoot_pct)
    handle.series = AnalysisPanel._sweep_series(gain, unstable)
    handle.data = (s.values, held(s.rise_time), over, over)
