"""The Panel app: one :class:`Tuner` per browser session."""

from __future__ import annotations

import html
import math
import threading
import time
from typing import Any
from urllib.parse import parse_qsl, urlencode

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource
from bokeh.plotting import figure

from nftsm.app import compute
from nftsm.app.controls import SECTION_TITLES, FieldSpec, law_specs, place_problems, resolve, scenario_specs

COLORS = ("#1f77b4", "#d62728")
SIGNAL_COLORS = {"x_e": "#1f77b4", "y_e": "#ff7f0e", "theta_e": "#2ca02c", "e1": "#9467bd", "e2": "#8c564b",
                 "tau1": "#e377c2", "tau2": "#17becf"}
DEFAULT_LAWS = ("nftsm", "pi_smc")
LAW_PARAMS = ("law_a", "law_b")
POLL_MS = 200

CSS = """
.nftsm-error { color: #b00020; font-size: 12px; max-width: 260px; }
.nftsm-metrics { border-collapse: collapse; font-size: 13px; }
.nftsm-metrics td, .nftsm-metrics th { border: 1px solid #ccc; padding: 2px 8px; text-align: right; }
.nftsm-metrics th:first-child { text-align: left; }
"""


def _css_key(key: str) -> str:
    return "nftsm-key-" + key.replace(".", "-").replace("_", "-")


def _parse(spec: FieldSpec, raw: str) -> Any:
    """A URL value (a string) as the control's type."""
    if spec.kind == "int":
        return int(float(raw))
    if spec.kind == "float":
        return float(raw)
    if spec.kind == "bool":
        return raw.lower() in ("1", "true", "yes")
    return raw


def _widget_value(spec: FieldSpec, value: Any) -> Any:
    """The value a control of ``spec`` starts at, given the scenario's or the URL's ``value``: a
    slider's number (its range's start for a non-finite number), a text box's number (or its text,
    which the schema refuses with its message), a choice, a flag."""
    if spec.kind in ("float", "int") and spec.finite:
        number = float(value)
        number = number if math.isfinite(number) else spec.soft_range[0]
        return int(number) if spec.kind == "int" else number
    if spec.kind in ("float", "int"):
        return _number_or_text(str(value))
    return bool(value) if spec.kind == "bool" else value


def _number_or_text(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text  # refused by the schema, with its message


class Field:
    """One control: its widget, a help icon and the pane beside it where its validation message shows.

    The widgets are made by :meth:`build`, when the field's section is first shown; until then
    the field holds the value its widget would start at (:func:`_widget_value`) and its message.
    ``on_change`` is called with the widget's value events.
    """

    def __init__(self, spec: FieldSpec, value: Any = None, on_change=None):
        self.spec = spec
        self.initial = _widget_value(spec, spec.default if value is None else value)
        self.on_change = on_change
        self.message = ""
        self.widget = self.help = self.error = self.view = None

    def build(self):
        """The field's row (widget, help, message), made on the first call."""
        if self.view is not None:
            return self.view
        spec, value = self.spec, self.initial
        common = {"label": spec.label, "css_classes": [_css_key(spec.key)], "width": 230}
        if spec.kind in ("float", "int") and spec.finite:
            start, end = spec.soft_range
            start, end = min(start, value), max(end, value)
            if spec.kind == "int":
                self.widget = pn.widgets.EditableIntSlider(start=int(start), end=int(end), step=1, value=value, **common)
            else:
                step = (end - start) / 200 if end > start else 0.01
                self.widget = pn.widgets.EditableFloatSlider(start=start, end=end, step=step, value=value,
                                                             format="0[.]000000", **common)
        elif spec.kind in ("float", "int"):  # a non-finite default (inf): a text box that takes 'inf'
            self.widget = pn.widgets.TextInput(value=str(value), **common)
        elif spec.kind == "choice":
            self.widget = pn.widgets.Select(options=list(spec.options), value=value, **common)
        else:
            self.widget = pn.widgets.Checkbox(value=value, **common)
        rule = f" Rule: {spec.rule}." if spec.rule else ""
        valid = f" Valid range: {spec.range_text()}." if spec.kind in ("float", "int") else ""
        self.help = pn.widgets.TooltipIcon(value=f"{spec.key}: {spec.help}{rule}{valid}")
        self.error = pn.pane.HTML(self.message, css_classes=["nftsm-error-pane"], width=260, margin=(0, 4))
        self.view = pn.Row(self.widget, self.help, self.error)
        if self.on_change is not None:
            self.widget.param.watch(self.on_change, "value")
        return self.view

    @property
    def value(self) -> Any:
        if self.widget is None:
            return self.initial
        if isinstance(self.widget, pn.widgets.TextInput):
            return _number_or_text(self.widget.value)
        return self.widget.value

    def show_error(self, message: str | None) -> None:
        self.message = "" if not message else (f'<div class="nftsm-error" data-key="{self.spec.key}">{html.escape(message)}</div>')
        if self.error is not None and self.error.object != self.message:
            self.error.object = self.message


class Tuner:
    """The app of one session: controls, two laws, plots, metrics, downloads, Monte Carlo."""

    def __init__(self, scenario_source: str = "paper-sine", laws: tuple[str, str] = DEFAULT_LAWS):
        from nftsm.control.registry import law_names
        from nftsm.scenario.schema import load_scenario

        self.base = load_scenario(scenario_source)
        query = self._query()
        self.run_count = 0
        self.last_good: dict[str, Any] | None = None
        self.law_select = [
            pn.widgets.Select(label=f"Law {'AB'[i]}", options=list(law_names()), value=query.get(LAW_PARAMS[i], laws[i]),
                              css_classes=[f"nftsm-law-{'ab'[i]}"], width=200)
            for i in range(2)
        ]
        self.fields: dict[str, Field] = {}
        self.sections: list[tuple[pn.Card, list[Field]]] = []  # the scenario's sections: their controls are made when shown
        for section, specs in scenario_specs(self.base).items():
            card = pn.Card(title=SECTION_TITLES[section], collapsed=section != "kinematic", width=560)
            self.sections.append((card, [self._field(spec, query) for spec in specs]))
            card.param.watch(lambda event, shown=len(self.sections) - 1: self._show_section(shown), "collapsed")
            if not card.collapsed:
                self._show_section(len(self.sections) - 1)
        self.law_cards = [pn.Card(title="", width=560) for _ in range(2)]
        for i in range(2):
            self._fill_law_card(i, query)
            self.law_select[i].param.watch(lambda event, i=i: self._law_changed(i), "value")
        self.banner = pn.pane.HTML("", css_classes=["nftsm-banner"], sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", css_classes=["nftsm-status"])
        self.metrics = pn.pane.HTML("", css_classes=["nftsm-metrics-pane"])
        self._build_plots()
        self.downloads = pn.Row(
            pn.widgets.FileDownload(callback=self._toml, filename="scenario.toml", label="Download scenario TOML",
                                    css_classes=["nftsm-download-toml"]),
            pn.widgets.FileDownload(callback=self._csv, filename="timeseries.csv", label="Download timeseries CSV",
                                    css_classes=["nftsm-download-csv"]),
        )
        self._build_monte_carlo()
        controls = pn.Column(pn.Row(*self.law_select), *self.law_cards, *(card for card, _ in self.sections), width=580)
        main = pn.Column(self.banner, self.status, self.metrics, self.downloads, self.figures, self.mc_view)
        self.view = pn.Row(controls, main, stylesheets=[CSS])
        self.update()
        if pn.state.curdoc is not None:
            pn.state.add_periodic_callback(self._poll, period=POLL_MS)

    # -- controls -------------------------------------------------------------------------------
    @staticmethod
    def _query() -> dict[str, str]:
        location = pn.state.location
        if location is None or not location.search:
            return {}
        return dict(parse_qsl(location.search.lstrip("?")))

    def _field(self, spec: FieldSpec, query: dict[str, str]) -> Field:
        value = None
        if spec.key in query:
            try:
                value = _parse(spec, query[spec.key])
            except (ValueError, OverflowError):  # not a number, or an int field given inf
                value = None
        field = Field(spec, value, on_change=self._changed)
        self.fields[spec.key] = field
        return field

    def _show_section(self, index: int) -> None:
        """Make the controls of a scenario section once it is shown (a collapsed Card is only its title)."""
        card, fields = self.sections[index]
        if not card.collapsed and not card.objects:
            card.objects = [field.build() for field in fields]

    @property
    def laws(self) -> tuple[str, str]:
        return self.law_select[0].value, self.law_select[1].value

    def _law_keys(self, law: str) -> list[str]:
        return [key for key in self.fields if key.startswith(f"controller.{law}.")]

    def _fill_law_card(self, i: int, query: dict[str, str]) -> None:
        law = self.law_select[i].value
        views = []
        for spec in law_specs(law, self.base):
            if spec.key in self.fields:  # the other side shows the same law: one set of fields, shown on both sides
                views.append(pn.pane.HTML(f"<i>{spec.key}: set under law {'BA'[i]}</i>"))
                continue
            views.append(self._field(spec, query).build())
        card = self.law_cards[i]
        card.title = f"Law {'AB'[i]}: {law} settings [controller.{law}]"
        card.objects = views or [pn.pane.HTML("<i>no settings</i>")]

    def _law_changed(self, i: int) -> None:
        used = {f"controller.{law}." for law in self.laws}
        for key in [k for k in self.fields if k.startswith("controller.") and not any(k.startswith(u) for u in used)]:
            del self.fields[key]
        self._fill_law_card(i, {})
        self.update()

    def values(self) -> dict[str, Any]:
        return {key: field.value for key, field in self.fields.items()}

    def _changed(self, event) -> None:
        self.update()

    # -- plots ----------------------------------------------------------------------------------
    def _build_plots(self) -> None:
        tools = "pan,wheel_zoom,box_zoom,reset,save"
        self.traj_source = ColumnDataSource(data={k: [] for k in ("x_r", "y_r", "x_a", "y_a", "x_b", "y_b")}, name="nftsm-trajectory")
        trajectory = figure(title="Trajectory against the reference", height=320, width=560, tools=tools, match_aspect=True,
                            x_axis_label="x (m)", y_axis_label="y (m)")
        trajectory.line("x_r", "y_r", source=self.traj_source, color="black", line_dash="dashed", legend_label="reference")
        self.traj_lines = [
            trajectory.line(f"x_{s}", f"y_{s}", source=self.traj_source, color=COLORS[i], legend_label=f"law {'AB'[i]}")
            for i, s in enumerate("ab")
        ]
        trajectory.legend.location = "top_left"
        self.sources, self.zoom_sources, self.titles = [], [], []
        columns = []
        for i in range(2):
            source = ColumnDataSource(data={k: [] for k in ("t", "x_e", "y_e", "theta_e", "e1", "e2", "tau1", "tau2")}, name=f"nftsm-law-{'ab'[i]}")
            zoom = ColumnDataSource(data={"t": [], "tau1": [], "tau2": []}, name=f"nftsm-zoom-{'ab'[i]}")
            self.sources.append(source)
            self.zoom_sources.append(zoom)
            figs = []
            for title, names, unit in (("Pose errors", ("x_e", "y_e", "theta_e"), "m, m, rad"),
                                       ("Speed errors", ("e1", "e2"), "m/s, rad/s"),
                                       ("Torques", ("tau1", "tau2"), "N m")):
                shared = {"x_range": figs[0].x_range} if figs else {}
                fig = figure(title=title, height=200, width=380, tools=tools, x_axis_label="t (s)", y_axis_label=unit, **shared)
                for name in names:
                    fig.line("t", name, source=source, color=SIGNAL_COLORS[name], legend_label=name)
                fig.legend.location = "top_right"
                fig.legend.label_text_font_size = "9px"
                figs.append(fig)
            fig = figure(title=f"Sampled torques, last {compute.ZOOM_SECONDS:g} s", height=200, width=380, tools=tools,
                         x_axis_label="t (s)", y_axis_label="N m")
            for name in ("tau1", "tau2"):
                fig.step("t", name, source=zoom, mode="after", color=SIGNAL_COLORS[name], legend_label=name)
            fig.legend.label_text_font_size = "9px"
            figs.append(fig)
            self.titles.append(pn.pane.HTML(""))
            columns.append(pn.Column(self.titles[i], *figs))
        self.figures = pn.Column(trajectory, pn.Row(*columns))

    # -- running --------------------------------------------------------------------------------
    def update(self) -> None:
        """Validate every control, show each problem beside its field, and rerun both laws when valid."""
        from nftsm.errors import NftsmError
        from nftsm.metrics import summary_metrics
        from nftsm.simulation.single import simulate

        laws = self.laws
        scenarios, problems = resolve(self.base, self.values(), laws)
        placed, rest = place_problems(problems, list(self.fields))
        for key, field in self.fields.items():
            field.show_error(placed.get(key))
        for card, fields in self.sections:  # a message in a collapsed section opens it
            if card.collapsed and any(field.message for field in fields):
                card.collapsed = False
        if problems:
            lines = "".join(f"<li>{html.escape(loc or 'scenario')}: {html.escape(msg)}</li>" for loc, msg in rest.items())
            self.banner.object = ('<div class="nftsm-invalid" style="color:#b00020">Invalid settings: the plots and metrics '
                                  f"show the last valid run.<ul>{lines}</ul></div>")
            return
        started = time.perf_counter()
        try:
            results = [simulate(s) for s in scenarios]
        except NftsmError as error:
            self.banner.object = (f'<div class="nftsm-invalid" style="color:#b00020">The run failed: {html.escape(str(error))}; '
                                  "the plots and metrics show the last valid run.</div>")
            return
        simulated = time.perf_counter() - started
        metrics = [summary_metrics(r) for r in results]
        self.run_count += 1
        self.last_good = {"laws": laws, "scenarios": scenarios, "results": results, "metrics": metrics}
        self.banner.object = ""
        self._draw(results, laws)
        self.metrics.object = compute.metrics_html(laws, metrics, self.run_count)
        self.status.object = (f'<span id="nftsm-status" data-run="{self.run_count}">run {self.run_count}: both laws simulated '
                              f"({results[0].t[-1]:g} s each) in {simulated * 1e3:.0f} ms on the server</span>")
        self._write_url()

    def _draw(self, results, laws) -> None:
        lines = [compute.plot_data(r) for r in results]
        (a, _), (b, _) = lines  # both laws run on the same time grid (duration and dt are shared)
        self.traj_source.data = {"x_r": a["x_r"], "y_r": a["y_r"], "x_a": a["x"], "y_a": a["y"], "x_b": b["x"], "y_b": b["y"]}
        for i, ((data, zoom), law) in enumerate(zip(lines, laws)):
            self.sources[i].data = {k: data[k] for k in self.sources[i].data}
            self.zoom_sources[i].data = zoom
            self.titles[i].object = f"<b style='color:{COLORS[i]}'>Law {'AB'[i]}: {html.escape(law)}</b>"

    def _write_url(self) -> None:
        location = pn.state.location
        if location is None:
            return
        params = {LAW_PARAMS[i]: law for i, law in enumerate(self.laws) if law != DEFAULT_LAWS[i]}
        for key, field in self.fields.items():
            value = field.value
            if value != field.spec.default:
                params[key] = value
        search = "?" + urlencode(params) if params else ""
        if location.search != search:
            location.search = search

    # -- downloads ------------------------------------------------------------------------------
    def _toml(self):
        import io

        good = self.last_good
        return io.StringIO(good["scenarios"][0].to_toml() if good else self.base.to_toml())

    def _csv(self):
        import io

        good = self.last_good
        if not good:
            return io.StringIO("")
        return io.StringIO(compute.timeseries_csv(good["results"], compute.labels_for(good["laws"])))

    # -- Monte Carlo ----------------------------------------------------------------------------
    def _build_monte_carlo(self) -> None:
        self.mc_limit = pn.widgets.IntInput(label="--limit (runs per law)", value=40, start=1, end=2000, width=180,
                                            css_classes=["nftsm-mc-limit"])
        self.mc_metric = pn.widgets.Select(label="histogram of", options=list(compute.MONTE_CARLO_METRICS), value="iae_x_e", width=180)
        self.mc_start = pn.widgets.Button(label="Run Monte Carlo", css_classes=["nftsm-mc-start"])
        self.mc_cancel = pn.widgets.Button(label="Cancel", disabled=True, css_classes=["nftsm-mc-cancel"])
        self.mc_progress = pn.widgets.Progress(value=0, max=1, width=300, visible=False)
        self.mc_status = pn.pane.HTML("", css_classes=["nftsm-mc-status"])
        self.mc_source = [ColumnDataSource(data={"left": [], "right": [], "top": []}, name=f"nftsm-mc-{'ab'[i]}") for i in range(2)]
        self.mc_figure = figure(title="Monte Carlo histogram", height=240, width=560, tools="pan,wheel_zoom,reset,save")
        for i in range(2):
            self.mc_figure.quad(left="left", right="right", top="top", bottom=0, source=self.mc_source[i], color=COLORS[i],
                                alpha=0.5, legend_label=f"law {'AB'[i]}")
        self.mc_start.on_click(lambda event: self.start_monte_carlo())
        self.mc_cancel.on_click(lambda event: self.cancel_monte_carlo())
        self.mc_metric.param.watch(lambda event: self._draw_monte_carlo(), "value")
        self.mc_thread: threading.Thread | None = None
        self.mc_cancelled = threading.Event()
        self.mc_state: dict[str, Any] = {}
        self.mc_view = pn.Card(
            pn.pane.HTML(f"Draws of the shipped sweep <code>{compute.MONTE_CARLO_SWEEP}</code> (disturbance amplitude and phase, "
                         "+-20 % mass and inertia mismatch, initial errors) around the current settings, for both laws."),
            pn.Row(self.mc_limit, self.mc_metric), pn.Row(self.mc_start, self.mc_cancel, self.mc_progress), self.mc_status,
            self.mc_figure, title="Monte Carlo of the current settings (background)", width=1000, collapsed=False,
        )

    def start_monte_carlo(self) -> None:
        if self.mc_thread is not None and self.mc_thread.is_alive() or not self.last_good:
            return
        good = self.last_good
        n = int(self.mc_limit.value)
        drawn = compute.monte_carlo_scenarios(good["scenarios"][0], n)
        by_law = {label: [s.with_overrides({"controller.kind": law}) for s in drawn]
                  for label, law in zip(compute.labels_for(good["laws"]), good["laws"])}
        total = sum(len(v) for v in by_law.values())
        self.mc_cancelled.clear()
        state = {"done": 0, "total": total, "rows": None, "finished": False, "started": time.perf_counter(), "labels": list(by_law)}
        self.mc_state = state

        def work():
            try:
                state["rows"] = compute.run_monte_carlo(by_law, chunk=8, progress=lambda d: state.__setitem__("done", d),
                                                        cancelled=self.mc_cancelled.is_set)
            except Exception as error:  # shown in the page, not lost in a thread
                state["error"] = str(error)
            state["finished"] = True

        self.mc_progress.max = total
        self.mc_progress.value = 0
        self.mc_progress.visible = True
        self.mc_start.disabled = True
        self.mc_cancel.disabled = False
        self.mc_status.object = f'<span data-state="running">running 0 / {total}</span>'
        self.mc_thread = threading.Thread(target=work, name="nftsm-monte-carlo", daemon=True)
        self.mc_thread.start()

    def cancel_monte_carlo(self) -> None:
        self.mc_cancelled.set()

    def _poll(self) -> None:
        state = self.mc_state
        if not state or state.get("reported"):
            return
        self.mc_progress.value = state["done"]
        if not state["finished"]:
            self.mc_status.object = f'<span data-state="running">running {state["done"]} / {state["total"]}</span>'
            return
        state["reported"] = True
        self.mc_start.disabled = False
        self.mc_cancel.disabled = True
        seconds = time.perf_counter() - state["started"]
        if "error" in state:
            self.mc_status.object = f'<span data-state="failed">failed: {html.escape(state["error"])}</span>'
            return
        word = "cancelled" if self.mc_cancelled.is_set() else "done"
        with pn.io.hold():  # one message: a page that says "done" already shows the histogram
            self._draw_monte_carlo()
            self.mc_status.object = f'<span data-state="{word}">{word}: {state["done"]} / {state["total"]} runs in {seconds:.1f} s</span>'

    def _draw_monte_carlo(self) -> None:
        state = self.mc_state
        if not state or not state.get("rows"):
            return
        metric = self.mc_metric.value
        values = [np.array([row[metric] for row in state["rows"].get(label, [])], dtype=float) for label in state["labels"]]
        finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.zeros(0)
        if finite.size == 0:
            return
        edges = np.histogram_bin_edges(finite, bins=20)
        for i, v in enumerate(values):
            counts, _ = np.histogram(v[np.isfinite(v)], bins=edges)
            self.mc_source[i].data = {"left": edges[:-1], "right": edges[1:], "top": counts}
        self.mc_figure.title.text = f"Monte Carlo histogram of {metric} ({', '.join(state['labels'])})"


def create_app(scenario: str = "paper-sine", laws: tuple[str, str] = DEFAULT_LAWS):
    """The app's page for one session (a Panel template around :class:`Tuner`)."""
    tuner = Tuner(scenario, laws)
    return pn.Column(pn.pane.HTML(f"<h2>nftsm tuner: {html.escape(tuner.base.name)}</h2>"), tuner.view)
