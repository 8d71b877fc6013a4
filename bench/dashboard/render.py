"""Drawing a :class:`~bench.dashboard.model.Snapshot` with rich: panels, sparklines, layout.

:func:`render` is a pure function of the snapshot and the terminal size, so tests print it
on a recording ``Console`` and read the text back. Layouts by size:

* **wide** (≥ 120 columns, ≥ 28 rows): vehicle, powertrain and battery side by side, the
  60-s sparklines beside the health panel, the bus panel with one row per id below;
* **compact** (80 × 24 and up): vehicle and battery, powertrain and health, and a short bus
  panel (summary and the busiest ids); sparklines only when there are ≥ 32 rows;
* **monitor** (no bench frame and no vehicle profile seen: a foreign bus decoded with a
  DBC, like ``cantools monitor``): the bus summary and one row per id with its decoded
  signals, as many as fit.

Faults, silent nodes, invalid estimates and a bus load over 80 % are drawn in bold red.
Sparklines use block characters, or ASCII (``.:-=+*#%@``) when the terminal is not UTF-8.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

from rich import box
from rich.console import Group, RenderableType
from rich.layout import Layout
from rich.panel import Panel
from rich.text import Text

from bench.dashboard.model import Reading, Snapshot

BLOCKS = "▁▂▃▄▅▆▇█"
ASCII_BLOCKS = " .:-=+*#%@"[1:]

SPARK_LABELS = {
    "speed_logged_kmh": "speed logged",
    "speed_sim_kmh": "speed sim",
    "f_ext_n": "F_ext",
    "motor_trq_nm": "motor torque",
    "soc_sim_pct": "SOC sim",
    "soc_logged_pct": "SOC logged",
    "batt_power_kw": "batt power",
}
SPARK_UNITS = {
    "speed_logged_kmh": "km/h",
    "speed_sim_kmh": "km/h",
    "f_ext_n": "N",
    "motor_trq_nm": "Nm",
    "soc_sim_pct": "%",
    "soc_logged_pct": "%",
    "batt_power_kw": "kW",
}
BAD = "bold red"
WARN = "yellow"


def sparkline(values: Sequence[float], width: int, *, ascii_only: bool = False) -> str:
    """``values`` (oldest first; NaN = no data, drawn as a space) as ``width`` characters,
    scaled between their own minimum and maximum; the newest value is at the right."""
    if width <= 0:
        return ""
    chars = ASCII_BLOCKS if ascii_only else BLOCKS
    vals = list(values)
    if len(vals) > width:  # average consecutive buckets down to the width, newest at the end
        step = len(vals) / width
        out = []
        for i in range(width):
            bucket = [v for v in vals[int(i * step) : int((i + 1) * step)] if not math.isnan(v)]
            out.append(sum(bucket) / len(bucket) if bucket else math.nan)
        vals = out
    good = [v for v in vals if not math.isnan(v)]
    if not good:
        return " " * width
    lo, hi = min(good), max(good)
    span = hi - lo
    text = []
    for v in vals:
        if math.isnan(v):
            text.append(" ")
        elif span <= 0:
            text.append(chars[len(chars) // 2 - 1])
        else:
            text.append(chars[min(len(chars) - 1, int((v - lo) / span * len(chars)))])
    return "".join(text).rjust(width)


def _fmt(r: Reading | None, digits: int = 1, stale_word: bool = True) -> Text:
    """``r`` with its unit; a stale reading is dim (and says so when ``stale_word``)."""
    if r is None:
        return Text("—", style="dim")
    t = Text(f"{r.value:.{digits}f} {r.unit}".strip())
    if r.stale:
        t.stylize("dim")
        if stale_word:
            t.append(" stale", style="dim italic")
    return t


def _cell(x: Text | str, style: str = "") -> Text:
    return x.copy() if isinstance(x, Text) else Text(str(x), style=style)


def text_table(
    rows: Sequence[Sequence[Text | str]],
    *,
    justify: str = "",
    max_widths: Sequence[int | None] = (),
    header: Sequence[str] | None = None,
    row_styles: Sequence[str] | None = None,
) -> Text:
    """Rows of cells as one no-wrap ``Text``, columns padded to their widest cell (``justify``
    has one letter per column, ``l``/``r``; ``max_widths`` truncates with an ellipsis). Much
    cheaper to draw 15 times a second than a rich ``Table``; the last column is never padded."""
    cells = [[_cell(c) for c in r] for r in rows]
    if header is not None:
        cells.insert(0, [Text(h, style="bold") for h in header])
    if not cells:
        return Text()
    ncol = max(len(r) for r in cells)
    widths = []
    for c in range(ncol):
        w = max((r[c].cell_len for r in cells if c < len(r)), default=0)
        cap = max_widths[c] if c < len(max_widths) else None
        widths.append(min(w, cap) if cap else w)
    out = Text(no_wrap=True, overflow="ellipsis")
    for k, r in enumerate(cells):
        if k:
            out.append("\n")
        line = Text()
        for c, cell in enumerate(r):
            w = widths[c]
            if cell.cell_len > w:
                cell.truncate(w, overflow="ellipsis")
            pad = " " * (w - cell.cell_len)
            right = c < len(justify) and justify[c] == "r"
            if c:
                line.append(" ")
            if right:
                line.append(pad)
            line.append_text(cell)
            if not right and c < ncol - 1:
                line.append(pad)
        if row_styles is not None and k - (header is not None) >= 0:
            st = row_styles[k - (header is not None)]
            if st:
                line.stylize(st)
        out.append_text(line)
    return out


class _Rows:
    """label / value / remark rows of a value panel."""

    def __init__(self) -> None:
        self.rows: list[list[Text | str]] = []

    def add(self, label: str, value: Text, extra: Text | str = "") -> None:
        self.rows.append(
            [Text(label, style="cyan"), value, extra if isinstance(extra, Text) else Text(extra, style="dim")]
        )

    def text(self) -> Text:
        return text_table(self.rows, justify="lrl")


def _delta(a: Reading | None, b: Reading | None, unit: str, digits: int = 1) -> str:
    if a is None or b is None:
        return ""
    return f"Δ {a.value - b.value:+.{digits}f} {unit}"


def vehicle_panel(s: Snapshot, words: bool = True) -> Panel:
    v = s.values.get
    fmt = functools.partial(_fmt, stale_word=words)
    g = _Rows()
    g.add("speed logged", fmt(v("speed_logged_kmh"), 1))
    g.add("speed sim", fmt(v("speed_sim_kmh"), 1), _delta(v("speed_sim_kmh"), v("speed_logged_kmh"), "km/h"))
    valid = "" if s.est_valid is None else ("valid" if s.est_valid else "INVALID")
    g.add("F_ext", fmt(v("f_ext_n"), 0), Text(valid, style="green" if s.est_valid else BAD))
    g.add("T_ext", fmt(v("t_ext_nm"), 0))
    g.add("distance", fmt(v("distance_km"), 2))
    for key, label, digits, valid_key in (
        ("mass_est_kg", "mass est", 0, "mass_valid"),
        ("grade_est_pct", "grade est", 1, "grade_valid"),
    ):
        r = v(key)
        if r is not None:
            ok = v(valid_key)
            good = ok is not None and bool(ok.value)
            g.add(
                label,
                fmt(r, digits) if good else Text(fmt(r, digits).plain, style="dim"),
                "" if good else "not yet valid",
            )
    return Panel(g.text(), title="vehicle", title_align="left", box=box.ROUNDED, padding=(0, 1))


def powertrain_panel(s: Snapshot, words: bool = True) -> Panel:
    v = s.values.get
    fmt = functools.partial(_fmt, stale_word=words)
    g = _Rows()
    req = v("motor_trq_req_nm")
    g.add("motor torque", fmt(v("motor_trq_nm"), 1), f"req {req.value:.1f}" if req else "")
    g.add("motor speed", fmt(v("motor_spd_rpm"), 0))
    g.add("throttle", fmt(v("throttle_pct"), 0))
    brake = v("brake_pct")
    g.add("brake", fmt(brake, 0), "friction" if brake and brake.value < -50 else "")
    logged = v("motor_trq_logged_nm") or v("brake_pressure_bar")
    if logged is not None:
        label = "torque logged" if v("motor_trq_logged_nm") else "brake logged"
        g.add(label, fmt(logged, 1))
    return Panel(g.text(), title="powertrain", title_align="left", box=box.ROUNDED, padding=(0, 1))


def battery_panel(s: Snapshot, words: bool = True) -> Panel:
    v = s.values.get
    fmt = functools.partial(_fmt, stale_word=words)
    g = _Rows()
    g.add("SOC sim", fmt(v("soc_sim_pct"), 2))
    g.add("SOC logged", fmt(v("soc_logged_pct"), 2), _delta(v("soc_sim_pct"), v("soc_logged_pct"), "%", 2))
    if v("soc_bms_pct") is not None:
        lim_d, lim_c = v("bms_max_dis_kw"), v("bms_max_chg_kw")
        lim = f"lim {lim_d.value:.0f}/{lim_c.value:.0f} kW" if lim_d and lim_c else ""
        g.add("SOC BMS", fmt(v("soc_bms_pct"), 1), lim)
    il = v("batt_current_logged_a")
    g.add("current", fmt(v("batt_current_a"), 1), f"log {il.value:.1f} A" if il else "")
    ul = v("batt_voltage_logged_v")
    g.add("voltage", fmt(v("batt_voltage_v"), 1), f"log {ul.value:.1f} V" if ul else "")
    g.add("power", fmt(v("batt_power_kw"), 2))
    el = s.energy_logged_kwh
    g.add("energy used", fmt(v("energy_used_kwh"), 3), f"log {el:.3f} kWh" if el is not None else "")
    k = s.kwh_per_100km
    g.add("kWh/100 km", Text("—", style="dim") if k is None else Text(f"{k:.1f}"))
    return Panel(g.text(), title="battery", title_align="left", box=box.ROUNDED, padding=(0, 1))


def spark_panel(s: Snapshot, width: int, *, ascii_only: bool = False) -> Panel:
    spark_w = max(8, width - 4 - 13 - 16)
    rows = []
    for key, label in SPARK_LABELS.items():
        hist = s.history.get(key, ())
        good = [x for x in hist if not math.isnan(x)]
        rng = f"{min(good):.0f}…{max(good):.0f} {SPARK_UNITS[key]}" if good else "no data"
        rows.append(
            [
                Text(label, style="cyan"),
                Text(sparkline(hist, spark_w, ascii_only=ascii_only), style="green"),
                Text(rng, style="dim"),
            ]
        )
    return Panel(
        text_table(rows, justify="llr"),
        title=f"last {s.history_s:.0f} s",
        title_align="left",
        box=box.ROUNDED,
        padding=(0, 1),
    )


def _node_detail(n) -> Text:
    t = Text()
    if n.faults:
        t.append(f"{', '.join(n.faults)} ", style=BAD)
    if n.silent:
        t.append(f"no status for {n.age_s:.1f} s ", style=BAD)
    if n.watchdog in ("WARN", "EXPIRED"):
        t.append(f"watchdog {n.watchdog} ", style=BAD)
    if n.lateness_us is not None:
        t.append(f"late {n.lateness_us:.0f}µs ")
    if n.misses is not None:
        t.append(f"miss {n.misses} ", style=WARN if n.misses else "")
    if n.step_p99_us is not None:
        t.append(f"p99 {n.step_p99_us:.0f}µs ", style="dim")
    if n.watchdog not in ("?", "DISABLED", "WARN", "EXPIRED"):
        t.append(f"wd {n.watchdog} ", style="dim")
    if n.counter_errors or n.checksum_errors:
        t.append(f"ctr {n.counter_errors} crc {n.checksum_errors}", style=WARN)
    return t


def health_rows(s: Snapshot) -> list[tuple[Text, Text, Text]]:
    """(label, state, detail) rows, the ones needing attention first."""
    rows: list[tuple[bool, tuple[Text, Text, Text]]] = []
    if s.est_valid is not None:
        detail = Text(f"stale: {', '.join(s.stale_inputs)}", style=BAD) if s.stale_inputs else Text("")
        rows.append(
            (
                not s.est_valid,
                (
                    Text("F_ext est", style="cyan"),
                    Text("valid" if s.est_valid else "INVALID", style="green" if s.est_valid else BAD),
                    detail,
                ),
            )
        )
    for n in s.nodes:
        state = "SILENT" if n.silent else ("FAULT" if n.faults and n.state == "RUN" else n.state)
        rows.append(
            (n.bad, (Text(n.node, style="cyan"), Text(state, style=BAD if n.bad else "green"), _node_detail(n)))
        )
    if s.bench_bad_frames or s.bench_counter_errors:
        rows.append(
            (
                True,
                (
                    Text("frames", style="cyan"),
                    Text("BAD", style=BAD),
                    Text(
                        f"{s.bench_bad_frames} bad checksum/length, {s.bench_counter_errors} counter errors", style=BAD
                    ),
                ),
            )
        )
    if not rows:
        return [(Text("no bench node seen", style="dim"), Text(""), Text(""))]
    rows.sort(key=lambda r: not r[0])  # stable: attention first, else DBC order
    return [r for _, r in rows]


def health_panel(s: Snapshot, max_rows: int | None = None) -> Panel:
    rows = health_rows(s)
    shown = rows if max_rows is None or len(rows) <= max_rows else rows[: max(1, max_rows - 1)]
    cells = [list(r) for r in shown]
    if len(shown) < len(rows):
        cells.append([Text(f"+{len(rows) - len(shown)} more", style="dim"), Text(""), Text("")])
    bad = any(n.bad for n in s.nodes) or s.est_valid is False or s.bench_bad_frames > 0
    return Panel(
        text_table(cells, justify="lll"),
        title="health",
        title_align="left",
        box=box.ROUNDED,
        border_style=BAD if bad else "",
        padding=(0, 1),
    )


def bus_summary(s: Snapshot, *, compact: bool = False) -> Text:
    b = s.bus
    t = Text()
    t.append(f"{b.total_fps:,.0f} frames/s", style="bold")
    t.append("  load ")
    t.append(f"{b.load_pct:.1f} %", style=BAD if b.load_pct > 80 else ("yellow" if b.load_pct > 50 else "green"))
    rate = f"{b.bitrate / 1000:g} kbit/s"
    if b.data_bitrate != b.bitrate:
        rate += f"/{b.data_bitrate / 1000:g}"
    t.append(f" @ {rate}" + ("" if compact else f" ({b.stuffing} stuffing)"), style="dim")
    t.append("  err " if compact else "  error frames ")
    t.append(str(b.error_frames), style=BAD if b.error_frames else "")
    t.append(
        f"  unknown {len(b.unknown_ids)}" if compact else f"  unknown ids {len(b.unknown_ids)}",
        style=WARN if b.unknown_ids else "",
    )
    if b.unknown_ids and not compact:
        shown = ", ".join(b.unknown_ids[:4]) + (" …" if len(b.unknown_ids) > 4 else "")
        t.append(f" ({shown}; {b.unknown_frames} frames)", style="dim")
    return t


def bus_panel(s: Snapshot, lines: int, *, signals: bool = True, by_rate: bool = False, compact: bool = False) -> Panel:
    """The bus panel in ``lines`` lines of content: the summary, then one row per id."""
    id_rows = list(s.bus.rows)
    if by_rate:
        id_rows.sort(key=lambda r: -r.fps)
    rows = max(0, lines - 2)  # summary and table header
    if len(id_rows) > rows:
        rows = max(0, rows - 1)  # room for the "… more" line
    shown = id_rows[:rows]
    cells: list[list[Text | str]] = []
    styles: list[str] = []
    for r in shown:
        styles.append(BAD if r.bad else ("dim" if r.fps == 0 else ""))
        cells.append(
            [
                r.id_text,
                Text(r.name or "unknown", style=WARN if r.name is None else ""),
                f"{r.fps:.0f}",
                str(r.dlc),
                r.signals if signals and r.signals else r.data_hex,
            ]
        )
    more = len(id_rows) - len(shown)
    parts: list[RenderableType] = [bus_summary(s, compact=compact)]
    if rows > 0:
        parts.append(
            text_table(
                cells,
                justify="llrrl",
                max_widths=(8, 22),
                row_styles=styles,
                header=["id", "message", "f/s", "dlc", "signals" if signals else "data"],
            )
        )
    if more > 0 and lines > 1:
        parts.append(Text(f"… {more} more ids", style="dim"))
    return Panel(Group(*parts), title="bus", title_align="left", box=box.ROUNDED, padding=(0, 1))


def header(s: Snapshot, bus_name: str) -> Text:
    t = Text()
    t.append(f" {s.title} ", style="bold reverse")
    if s.operator.paused:
        t.append(" PAUSED", style="bold yellow")
    if s.operator.listen_only:
        t.append(" listen-only", style="bold magenta")
    t.append(f"  t {s.elapsed_s:,.1f} s")
    if bus_name:
        t.append(f"  {bus_name}")
    if s.operator.note:
        t.append(f"  {s.operator.note}", style="dim")
    return t


def footer(s: Snapshot) -> Text:
    t = Text()
    keys = [("space", "resume" if s.operator.paused else "pause"), ("r", "reset energy"), ("c", "clear fault")]
    for k, label in keys:
        t.append(f" {k} ", style="reverse dim" if s.operator.listen_only else "reverse")
        t.append(f" {label} ", style="dim strike" if s.operator.listen_only else "")
    t.append(" q ", style="reverse")
    t.append(" quit ")
    if s.operator.listen_only:
        t.append(" (listen-only: nothing is sent)", style="magenta")
    elif s.operator.last_command:
        t.append(f" sent {s.operator.last_command}", style="dim")
    return t


def layout_kind(s: Snapshot, width: int, height: int) -> str:
    """Which layout :func:`render` picks: ``wide``, ``compact`` or ``monitor``."""
    if not s.has_bench:
        return "monitor"
    return "wide" if width >= 120 and height >= 28 else "compact"


def render(s: Snapshot, width: int, height: int, *, bus_name: str = "", ascii_only: bool = False) -> Layout:
    """The whole screen for ``s`` at ``width`` × ``height`` characters."""
    root = Layout()
    kind = layout_kind(s, width, height)
    words = kind == "wide"  # the word "stale" only where there is room
    top = Layout(header(s, bus_name), size=1)
    bottom = Layout(footer(s), size=1)
    body_h = max(0, height - 2)
    if kind == "monitor":
        body = Layout(bus_panel(s, max(1, body_h - 2), signals=True, compact=width < 100))
        root.split_column(top, body, bottom)
        return root
    health_n = len(health_rows(s))
    row1_h = 9 + (1 if s.values.get("soc_bms_pct") is not None else 0)  # battery panel rows + borders
    if kind == "wide":
        row1 = Layout(size=row1_h)
        row1.split_row(
            Layout(vehicle_panel(s, words)), Layout(powertrain_panel(s, words)), Layout(battery_panel(s, words))
        )
        row2_h = max(len(SPARK_LABELS), health_n) + 2
        row2 = Layout(size=row2_h)
        spark_w = int(width * 0.55)
        row2.split_row(Layout(spark_panel(s, spark_w, ascii_only=ascii_only), size=spark_w), Layout(health_panel(s)))
        bus_h = max(3, body_h - row1_h - row2_h)
        row3 = Layout(bus_panel(s, bus_h - 2, signals=True), size=bus_h)
        root.split_column(top, row1, row2, row3, bottom)
        return root
    # compact
    row1 = Layout(size=row1_h)
    row1.split_row(Layout(vehicle_panel(s, words)), Layout(battery_panel(s, words)))
    pt_h = 6 + (1 if (s.values.get("motor_trq_logged_nm") or s.values.get("brake_pressure_bar")) else 0)
    row2_h = max(pt_h, min(health_n, 5) + 2)
    row2 = Layout(size=row2_h)
    row2.split_row(Layout(powertrain_panel(s, words)), Layout(health_panel(s, max_rows=row2_h - 2)))
    rows = [top, row1, row2]
    used = row1_h + row2_h
    if height >= 32:
        rows.append(Layout(spark_panel(s, width, ascii_only=ascii_only), size=len(SPARK_LABELS) + 2))
        used += len(SPARK_LABELS) + 2
    bus_h = max(3, body_h - used)
    rows.append(Layout(bus_panel(s, bus_h - 2, signals=width >= 100, by_rate=True, compact=width < 100), size=bus_h))
    rows.append(bottom)
    root.split_column(*rows)
    return root
