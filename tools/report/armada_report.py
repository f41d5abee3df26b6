#!/usr/bin/env python3
"""The renderer behind `armada report`: figures (PNG + SVG) and one self-contained HTML page.

    armada_report.py run   DATA_JSON OUT_DIR   a run's figures and report.html
    armada_report.py sweep DATA_JSON OUT_DIR   a sweep's heatmaps and sweep.html

DATA_JSON is written by io/src/report.cpp, which computes everything that needs the model
(V, U, kinetic energy, f(q2), the Lemma 2.1 curves, the desired shape). This script only reads and
draws, so it can never disagree with the C++ physics. Bad input ends in one line on stderr,
`armada report: error: ...`, and exit code 2 (armada's "bad input").
"""

import argparse
import base64
import html
import io
import json
import os
import sys

import warnings

import matplotlib
import numpy as np

matplotlib.use("Agg")  # headless: report runs on build machines and over ssh
# A one-row trajectory (a run stopped at once) gives axes of zero extent, which matplotlib widens
# itself and warns of on stderr; the figure is right, and a user's terminal is not its log.
warnings.filterwarnings("ignore", message="Attempting to set identical", category=UserWarning)

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FixedLocator, MaxNLocator, NullFormatter  # noqa: E402
from matplotlib.transforms import offset_copy  # noqa: E402

EXIT_BAD_INPUT = 2
EXIT_RUNTIME = 3  # a figure or page that could not be written (a full disk): armada's exit codes
DPI = 130
MAX_POINTS = 4000  # per curve: beyond that a figure only grows, it shows nothing more
LOG_FLOOR = 1e-16  # errors reach exactly 0 on some rows; log axes need a floor
# trajectory.csv holds q with 9 significant digits (TrajectoryWriter's %.9g): q1 is off by at most
# this times max(1, |q1|), so smaller differences of q1 and f(q2) are rounding, not physics.
CSV_RESOLUTION_RAD = 5e-9
MIN_ARROW_PATH_M = 1e-4  # a shorter end-effector path gets no direction arrowheads: it barely moved
LONG_RUN_S = 60.0  # longer runs get a second column of panels on their first seconds
JOINT_ZOOM_RUN_S = 10.0  # longer runs get a second velocity panel on their first seconds
MIN_JOINT_SPAN_RAD = 0.01
MOTION_SHARE = 0.05  # joints faster than this share of the run's peak |q̇| count as "in motion"
MAX_DECADE_LABELS = 8  # a log axis over more decades labels every 2nd (3rd, …) one
EVENT_LABEL_CHARS = 34  # longer event texts are cut on figures (the HTML lists them whole)
# Figures a run or sweep may write; ones not written this time are removed from OUT_DIR so it
# never shows a figure of another run.
KNOWN_FIGURES = ("trajectories", "distance_errors", "joints", "lemma", "energy", "links",
                 "heatmap", "settle_time", "verdicts")
# Verdicts (docs/verdicts.md) in the order the verdict figure stacks them, with their colours.
VERDICT_COLOURS = (("converged", "tab:green"), ("still-converging", "yellowgreen"), ("stalled", "tab:purple"),
                   ("energy-pumping", "tab:red"), ("sampling", "tab:olive"), ("inaccurate", "tab:orange"),
                   ("diverged", "black"),
                   ("not-converged", "tab:brown"), ("no-data", "tab:cyan"), ("held", "tab:pink"), ("refused", "0.75"), ("failed", "0.45"))

plt.rcParams.update({
    "svg.hashsalt": "armada-report",  # stable ids: the same data gives byte-identical SVG
    "svg.fonttype": "none",
    "font.size": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.fontsize": 8,
    "legend.framealpha": 0.85,
})


class InputError(Exception):
    """Input the user (or the C++ side) got wrong: one line and exit 2, never a traceback."""


def user_words(message):
    """DATA_JSON is this script's input, made by armada from the run's files: name those instead."""
    for internal, theirs in (("DATA_JSON summary", "summary.json"), ("DATA_JSON results", "results.json"),
                             ("DATA_JSON revisions", "the scenario's formation revisions"),
                             ("DATA_JSON", "the report's data (from summary.json and scenario.txtpb)")):
        message = message.replace(internal, theirs)
    return message


# ---- reading DATA_JSON -------------------------------------------------------------------------

_REQUIRED = object()


def camel(name):
    head, *rest = name.split("_")
    return head + "".join(part[:1].upper() + part[1:] for part in rest)


def field(obj, name, where, default=_REQUIRED):
    """obj[name], also under protobuf JSON's lowerCamelCase spelling (summary/results.json may be
    printed either way)."""
    if not isinstance(obj, dict):
        raise InputError(f"{where}: expected a JSON object")
    for key in (name, camel(name)):
        if key in obj and obj[key] is not None:
            return obj[key]
    if default is _REQUIRED:
        raise InputError(f'{where}: missing "{name}"')
    return default


def listing(obj, name, where, default=_REQUIRED):
    value = field(obj, name, where, default)
    if not isinstance(value, list):
        raise InputError(f'{where}: "{name}" should be a list')
    return value


def optional(obj, name, where="DATA_JSON summary"):
    return field(obj, name, where, None)


def number(value, where):
    """A JSON number, or a string holding one (protobuf JSON prints 64-bit integers as strings)."""
    try:
        if isinstance(value, bool):
            raise ValueError
        return float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {value!r} is not a number") from None


def number_list(value, length, where):
    if not isinstance(value, list) or (length is not None and len(value) != length):
        raise InputError(f"{where}: expected a list of {length or 'some'} numbers")
    return [number(v, where) for v in value]


def load_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except OSError as e:
        raise InputError(f"{path}: {e.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None


def resolve(path, base_dir, where):
    if not isinstance(path, str) or not path:
        raise InputError(f"{where}: expected a file path")
    return path if os.path.isabs(path) else os.path.join(base_dir, path)


def parse_arms(data):
    arms = []
    for n, a in enumerate(listing(data, "arms", "DATA_JSON")):
        where = f"DATA_JSON arms[{n}]"
        curve = listing(a, "reachable_curve_m", where, [])
        arms.append({
            "id": int(number(field(a, "id", where), where)),
            "pa": field(a, "actuation", where) == "PA",
            "base": number_list(field(a, "base_m", where), 2, where),
            "lengths": number_list(field(a, "link_lengths_m", where), 2, where),
            "curve": np.array([number_list(p, 2, where) for p in curve]).reshape(-1, 2),
        })
    if not arms:
        raise InputError("DATA_JSON: no arms")
    return arms


def parse_revisions(data):
    revisions = []
    for n, r in enumerate(listing(data, "revisions", "DATA_JSON")):
        where = f"DATA_JSON revisions[{n}]"
        settle = field(r, "settle_time_s", where, None)
        edges = [(int(number(field(e, "tail", where), where)), int(number(field(e, "head", where), where)),
                  number(field(e, "distance_m", where), where)) for e in listing(r, "edges", where)]
        revisions.append({"number": int(number(field(r, "revision", where), where)),
                          "t_start": number(field(r, "t_start_s", where, 0.0), where),
                          "settle": None if settle is None else number(settle, where),
                          "converged": bool(field(r, "converged", where, False)),
                          "edges": edges})
    if not revisions:
        raise InputError("DATA_JSON: no revisions")
    return revisions


def parse_events(data):
    events = []
    for n, e in enumerate(listing(data, "events", "DATA_JSON", [])):
        where = f"DATA_JSON events[{n}]"
        label = str(field(e, "label", where))
        short = str(field(e, "short_label", where, label))
        if len(short) > EVENT_LABEL_CHARS:  # cut at a word, so what is left still reads
            short = short[:short.rfind(" ", 0, EVENT_LABEL_CHARS)].rstrip(" ,;:") + " …"
        events.append({"t": number(field(e, "t_s", where), where), "label": label, "short": short})
    return events


# ---- reading the CSV files ---------------------------------------------------------------------

def read_csv(path, what):
    """A numeric CSV with a header as ({column: index}, rows × columns array)."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise InputError(f"{what} {path}: {e.strerror}") from None
    header, _, body = text.partition("\n")
    names = header.strip().split(",")
    body = body.rstrip("\n")
    if not body:
        raise InputError(f"{what} {path}: a header but no rows")
    # armada leaves a cell empty where a revision has fewer edges than the widest one (and U is
    # empty when the arms' gains differ); loadtxt needs a number there. Twice, since ",,," holds
    # two overlapping ",,".
    body = body.replace(",,", ",nan,").replace(",,", ",nan,").replace(",\n", ",nan\n")
    if body.endswith(","):
        body += "nan"
    try:
        rows = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=float)
    except ValueError as e:
        raise InputError(f"{what} {path}: {e}") from None
    if rows.shape[1] != len(names):
        raise InputError(f"{what} {path}: {rows.shape[1]} fields per row, the header names {len(names)}")
    return {name: k for k, name in enumerate(names)}, rows, path


def column(table, name, what):
    index, rows, path = table
    if name not in index:
        raise InputError(f"{what} {path}: missing column {name}")
    values = rows[:, index[name]].copy()
    values[~np.isfinite(values)] = np.nan  # a diverged run's inf would break the axes
    return values


def load_run_series(data, arms, revisions, base_dir):
    """Every curve the run figures need, at full resolution, keyed by name."""
    traj_path = resolve(field(data, "trajectory_csv", "DATA_JSON"), base_dir, "DATA_JSON trajectory_csv")
    series_path = resolve(field(data, "series_csv", "DATA_JSON"), base_dir, "DATA_JSON series_csv")
    traj = read_csv(traj_path, "trajectory.csv")
    series = read_csv(series_path, "series.csv")
    if len(series[1]) != len(traj[1]):
        raise InputError(f"series.csv has {len(series[1])} rows, trajectory.csv {len(traj[1])}: not the same run")
    s = {"t": column(traj, "t_s", "trajectory.csv"), "revision": column(traj, "revision", "trajectory.csv")}
    if not np.isfinite(s["revision"]).all() or not np.isfinite(s["t"]).all():
        raise InputError(f"trajectory.csv {traj_path}: a row without t_s or revision")
    for a in arms:
        p = f"arm{a['id']}_"
        for key in ("q1_rad", "q2_rad", "q1_dot_rad_s", "q2_dot_rad_s", "x_m", "y_m"):
            s[p + key] = column(traj, p + key, "trajectory.csv")
        if a["pa"]:
            s[p + "f_q2_rad"] = column(series, p + "f_q2_rad", "series.csv")
    for key in ("potential_V", "lyapunov_U", "kinetic_J"):
        s[key] = column(series, key, "series.csv")
    s["errors"] = edge_errors(traj, s["revision"], revisions)
    return s


def edge_errors(traj, revision_column, revisions):
    """rows × max-edges matrix of ‖z_k‖ − d_k, NaN where edge k is not in the row's revision."""
    width = max(len(r["edges"]) for r in revisions)
    errors = np.stack([column(traj, f"edge{k + 1}_err_m", "trajectory.csv") for k in range(width)], axis=1)
    by_number = {r["number"]: r for r in revisions}
    for number_ in np.unique(revision_column):
        if int(number_) not in by_number:
            raise InputError(f"trajectory.csv: rows of revision {int(number_)}, which DATA_JSON revisions lacks")
        # Older writers put 0 rather than nothing beyond a revision's edges.
        errors[revision_column == number_, len(by_number[int(number_)]["edges"]):] = np.nan
    return errors


def segments(revision_column):
    """(revision, first row, one past the last row) for each run of equal revision numbers."""
    change = np.flatnonzero(np.diff(revision_column) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(revision_column)]])
    return [(int(revision_column[a]), a, b) for a, b in zip(starts, ends)]


def sample(values, keep=()):
    """Row indices to draw values from: at most ~MAX_POINTS, the rows in keep (revision edges) and
    the ends. Min/max decimation: evenly spaced rows would skip a peak lasting a few milliseconds
    (q̇ a step after t = 0), so every bucket gives the rows of its smallest and largest value, and
    one non-finite row if it has any, so gaps stay gaps."""
    values = np.asarray(values, dtype=float)
    n = len(values)
    keep = np.asarray(keep, dtype=int)
    if n <= MAX_POINTS:
        return np.arange(n)
    buckets = MAX_POINTS // 2
    size = -(-n // buckets)
    padded = np.full(buckets * size, np.nan)
    padded[:n] = values
    grid = padded.reshape(buckets, size)
    bad = ~np.isfinite(grid)
    first = np.arange(buckets) * size
    picks = [first + np.argmin(np.where(bad, np.inf, grid), axis=1),
             first + np.argmax(np.where(bad, -np.inf, grid), axis=1),
             (first + np.argmax(bad, axis=1))[bad.any(axis=1)], [0, n - 1], keep]
    rows = np.unique(np.concatenate(picks).astype(int))
    return rows[rows < n]  # the padding's rows


def sample_all(columns, keep=()):
    """sample() for curves drawn against the same rows (x and y of a path): the union of each's."""
    return np.unique(np.concatenate([sample(c, keep) for c in columns]))


def draw(ax, t, values, keep=(), *args, **kwargs):
    """values against t through sample(): the curve's own extremes are the rows kept."""
    rows = sample(values, keep)
    return ax.plot(t[rows], values[rows], *args, **kwargs)


# ---- figure helpers ----------------------------------------------------------------------------

class WriteError(Exception):
    """An output that could not be written: exit 3 naming the file (not the input's fault)."""


def written_atomically(path, write):
    """Calls write(tmp_path), then renames the result to path: a failed write leaves no torn or
    empty file under the real name, and the error names the file."""
    tmp = path + ".partial"
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise WriteError(f"{path}: write failed: {e.strerror or e}") from None


def save(fig, out_dir, name, title, written):
    for ext, kwargs in ((".png", {"dpi": DPI, "metadata": {"Software": None}}), (".svg", {"metadata": {"Date": None}})):
        written_atomically(os.path.join(out_dir, name + ext),
                           lambda tmp, ext=ext, kwargs=kwargs: fig.savefig(tmp, format=ext[1:], **kwargs))
    plt.close(fig)
    written.append({"name": name, "title": title, "png": name + ".png", "svg": name + ".svg"})


def arm_colours(arms):
    cmap = plt.get_cmap("tab10" if len(arms) <= 10 else "tab20")
    return {a["id"]: cmap(k % cmap.N) for k, a in enumerate(arms)}


def arm_label(arm):
    return f"arm {arm['id']} ({'PA' if arm['pa'] else 'FA'})"


def mark_events(axes, events, t_range):
    """Dotted verticals on every time axis; the text only on the top one, to keep panels clear."""
    for n, ax in enumerate(axes):
        for e in events:
            if not t_range[0] <= e["t"] <= t_range[1]:
                continue
            ax.axvline(e["t"], color="0.35", ls=":", lw=1.0, zorder=1)
            if n == 0:
                label_line(ax, e["t"], e["short"], fontsize=7, color="0.25",
                           bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1})


def log_or_linear(ax, values, label):
    """Log scale when nothing is negative and something is positive (zeros are then left out);
    the axis label says which."""
    finite = values[np.isfinite(values)]
    if finite.size and finite.min() >= 0 and finite.max() > 0:
        ax.set_yscale("log")
        ax.set_ylabel(label + (" (log scale, zeros left out)" if finite.min() == 0 else " (log scale)"))
        return np.where(values > 0, values, np.nan)
    ax.set_ylabel(label)
    return values


# ---- run figures -------------------------------------------------------------------------------

def elbow_positions(arm, s, rows):
    """Elbow positions at rows from core/src/arm.cpp's ee_offset convention (x = −L1 sin q1 − …), or
    None if that convention does not reproduce the recorded end-effector (then arms are not drawn
    rather than drawn wrong)."""
    (bx, by), (l1, l2) = arm["base"], arm["lengths"]
    p = f"arm{arm['id']}_"
    q1, q2 = s[p + "q1_rad"][rows], s[p + "q2_rad"][rows]
    ex, ey = bx - l1 * np.sin(q1), by + l1 * np.cos(q1)
    x, y = ex - l2 * np.sin(q1 + q2), ey + l2 * np.cos(q1 + q2)
    if not np.allclose([x, y], [s[p + "x_m"][rows], s[p + "y_m"][rows]], atol=1e-6 * (l1 + l2)):
        return None
    return ex, ey


def summary_arm(data, arm_id):
    arms = field(field(data, "summary", "DATA_JSON"), "arms", "DATA_JSON summary", [])
    return next((a for a in arms if isinstance(a, dict) and a.get("id") == arm_id), {})


def desired_edges(data, revisions):
    wanted = field(data, "desired_revision", "DATA_JSON", revisions[-1]["number"])
    return next((r["edges"] for r in revisions if r["number"] == wanted), revisions[-1]["edges"])


def plot_trajectories(data, arms, revisions, s, keep, out_dir, written):
    colours = arm_colours(arms)
    desired = np.array([number_list(p, 2, "DATA_JSON desired_final_m")
                        for p in listing(data, "desired_final_m", "DATA_JSON")]).reshape(-1, 2)
    if len(desired) != len(arms):
        raise InputError(f"DATA_JSON desired_final_m: {len(desired)} points for {len(arms)} arms")
    index_of = {a["id"]: k for k, a in enumerate(arms)}
    fig, (whole, zoom) = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1, 1.25]})
    ends = [0, len(s["t"]) - 1]
    for ax in (whole, zoom):
        for tail, head, _ in desired_edges(data, revisions):
            if tail in index_of and head in index_of:
                pts = desired[[index_of[tail], index_of[head]]]
                ax.plot(pts[:, 0], pts[:, 1], ls="--", color="0.45", lw=1.0, zorder=2)
        # Small and above the end markers: a settled arm's ○ sits right on its desired point.
        ax.plot(desired[:, 0], desired[:, 1], "D", ms=3.5, mfc="none", mec="0.15", mew=1.0, zorder=6)
        for a in arms:
            c, p = colours[a["id"]], f"arm{a['id']}_"
            x, y = s[p + "x_m"], s[p + "y_m"]
            rows = sample_all((x, y), keep)
            ax.plot(x[rows], y[rows], color=c, lw=1.6, zorder=3)
            ax.plot(x[0], y[0], "x", color=c, ms=9, mew=2, zorder=4)
            ax.plot(x[-1], y[-1], "o", color=c, ms=8, mfc="none", mew=1.8, zorder=4)
            if len(a["curve"]):
                ax.plot(a["curve"][:, 0], a["curve"][:, 1], ls=":", color=c, lw=1.3, alpha=0.9, zorder=2)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for a in arms:
        c = colours[a["id"]]
        whole.plot(*a["base"], "s", color=c, ms=7, zorder=4)
        elbows = elbow_positions(a, s, ends)
        if elbows is not None:
            p = f"arm{a['id']}_"
            for k, alpha in ((0, 0.3), (1, 0.9)):  # the pose at the start (faint) and at the end
                whole.plot([a["base"][0], elbows[0][k], s[p + "x_m"][ends[k]]],
                           [a["base"][1], elbows[1][k], s[p + "y_m"][ends[k]]], color=c, lw=2.2, alpha=alpha,
                           solid_capstyle="round", zorder=3)
        direction_arrows(zoom, s[f"arm{a['id']}_x_m"], s[f"arm{a['id']}_y_m"], c)
    whole.set_aspect("equal", adjustable="datalim")
    whole.set_title("workspace: bases (■), arm poses at start (faint) and end")
    zoom_to_paths(zoom, arms, s, desired)
    zoom.set_title("end-effector paths (arrowheads: direction of travel)")
    handles = [Line2D([], [], color=colours[a["id"]], lw=2, label=arm_label(a)) for a in arms]
    handles += [Line2D([], [], marker="x", color="k", ls="none", mew=2, label="start"),
                Line2D([], [], marker="o", color="k", ls="none", mfc="none", label="end"),
                Line2D([], [], marker=arrowhead(1.0, 0.0), color="k", ls="-", lw=1.2, ms=7, mew=0,
                       label="direction of travel"),
                Line2D([], [], marker="D", color="0.45", ls="--", ms=3.5, mfc="none", mec="0.15",
                       label="desired formation (final)")]
    if any(a["pa"] for a in arms):
        handles.append(Line2D([], [], color="0.3", ls=":", lw=1.3, label="PA reachable curve (Lemma 2.1), arm colour"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), frameon=False)
    fig.suptitle(f"{data.get('scenario', '')}: end-effector trajectories")
    fig.tight_layout(rect=(0, 0.07 if len(handles) <= 6 else 0.1, 1, 0.97))
    save(fig, out_dir, "trajectories", "End-effector trajectories", written)


def direction_arrows(ax, x, y, colour, fractions=(0.1, 0.3, 0.6)):
    """Arrowheads at fractions of the path's arc length: a path that goes out and back along the
    same curve otherwise reads as a one-way move whose start and end coincide. Each sits a few
    points to the left of its direction of travel, so the way out and the way back show on
    opposite sides of the line instead of on top of each other."""
    finite = np.isfinite(x) & np.isfinite(y)
    x, y = x[finite], y[finite]
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    if len(arc) < 2 or arc[-1] < MIN_ARROW_PATH_M:
        return
    for fraction in fractions:
        head = min(int(np.searchsorted(arc, fraction * arc[-1])), len(arc) - 1)
        # the direction over the last 1 % of arc before the head, not one step: steps of a
        # settling arm are nanometres and their direction is noise
        tail = min(int(np.searchsorted(arc, (fraction - 0.01) * arc[-1])), head - 1)
        dx, dy = x[head] - x[tail], y[head] - y[tail]
        norm = np.hypot(dx, dy)
        if norm == 0:
            continue
        # The paths' axes keep x and y at one scale, so a data direction is a screen direction. A
        # marker, not an annotate arrow: that one's head flips when its shaft is shorter than it.
        lane = offset_copy(ax.transData, fig=ax.figure, x=-3.0 * dy / norm, y=3.0 * dx / norm, units="points")
        ax.plot(x[head], y[head], marker=arrowhead(dx / norm, dy / norm), ms=8, mew=0, color=colour,
                transform=lane, zorder=5)


def arrowhead(ux, uy):
    """A marker: a notched arrowhead pointing along the unit vector (ux, uy)."""
    shape = np.array([[1.0, 0.0], [-0.7, 0.7], [-0.3, 0.0], [-0.7, -0.7], [1.0, 0.0]])
    return shape @ np.array([[ux, uy], [-uy, ux]])


def zoom_to_paths(ax, arms, s, desired):
    """Limits around the paths and the desired shape only: the reachable curves and bases would
    shrink a 0.4 m formation to a dot."""
    xs = np.concatenate([s[f"arm{a['id']}_x_m"] for a in arms] + [desired[:, 0]])
    ys = np.concatenate([s[f"arm{a['id']}_y_m"] for a in arms] + [desired[:, 1]])
    lo = np.array([np.nanmin(xs), np.nanmin(ys)])
    hi = np.array([np.nanmax(xs), np.nanmax(ys)])
    pad = max(0.12 * float(np.max(hi - lo)), 0.02)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="datalim")


def early_window(t, share, floor_s):
    """The first max(floor_s, share of the run) of t, as (t_end, one past its last row)."""
    t_end = t[0] + max(floor_s, share * (t[-1] - t[0]))
    return t_end, int(np.searchsorted(t, t_end, side="right"))


def plot_distance_errors(data, revisions, events, s, out_dir, written):
    t = s["t"]
    tolerance = number(field(data, "tolerance_m", "DATA_JSON"), "DATA_JSON tolerance_m")
    long_run = t[-1] - t[0] > LONG_RUN_S
    # In a long run the first seconds (the undershoot of some edges) are a few pixels wide: a
    # second column shows them.
    columns = 2 if long_run else 1
    fig, axes = plt.subplots(2, columns, figsize=(13 if long_run else 10, 7), sharey="row", squeeze=False,
                             gridspec_kw={"height_ratios": [3, 2], "width_ratios": [2.2, 1][:columns]})
    windows = [(0, len(t))]
    if long_run:
        t_end, end_row = early_window(t, 0.05, 5.0)
        windows.append((0, end_row))
    ends = {number_: t[b - 1] for number_, _, b in segments(s["revision"])}
    for (top, bottom), (first, end) in zip(axes.T, windows):
        draw_distance_errors(top, bottom, revisions, s, tolerance, first, end)
        t_range = (t[first], t[end - 1])
        mark_revisions(top, bottom, revisions, events, t_range, ends)
        mark_events((top, bottom), events, t_range)
        for ax in (top, bottom):
            ax.set_xlim(*t_range)
        top.sharex(bottom)
        top.tick_params(labelbottom=False)
        bottom.set_xlabel("t [s]")
    top, bottom = axes[:, 0]
    top.set_ylabel("‖z_k‖ − d_k [m]")
    handles, labels = top.get_legend_handles_labels()
    top.legend(handles, labels, loc="upper right", ncol=max(1, (len(labels) + 1) // 6), title="edge (tail–head)")
    bottom.set_ylabel("max |error| [m] (log scale)")
    bottom.legend(loc="lower left")  # the error falls from the top left: this corner stays empty
    title = f"{data.get('scenario', '')}: inter-agent distance errors"
    if long_run:
        axes[0, 0].set_title("whole run")
        axes[0, 1].set_title(f"first {t_end - t[0]:.3g} s")
        fig.suptitle(title)
    else:
        top.set_title(title)
    fig.tight_layout()
    save(fig, out_dir, "distance_errors", "Distance errors", written)


def draw_distance_errors(top, bottom, revisions, s, tolerance, first, end):
    """Rows first..end of the signed errors (top) and of the worst one (bottom, log)."""
    t, errors = s["t"], s["errors"]
    by_number = {r["number"]: r for r in revisions}
    top.axhspan(-tolerance, tolerance, color="tab:green", alpha=0.18, lw=0, label=f"±tolerance ({tolerance:g} m)")
    colour_of, cmap = {}, plt.get_cmap("tab10")
    for number_, a, b in segments(s["revision"]):
        a, b = max(a, first), min(b, end)
        if a >= b:
            continue
        for k, (tail, head, _) in enumerate(by_number[number_]["edges"]):
            label = f"{tail}–{head}"
            fresh = label not in colour_of
            colour = colour_of.setdefault(label, cmap(len(colour_of) % cmap.N))
            # lines break at revision changes: each revision's edges are their own
            draw(top, t[a:b], errors[a:b, k], (), color=colour, lw=1.3, label=label if fresh else None)
    worst = np.clip(np.fmax.reduce(np.abs(errors[first:end]), axis=1), LOG_FLOOR, None)
    draw(bottom, t[first:end], worst, (), color="k", lw=1.2, label="max_k |‖z_k‖ − d_k|")
    bottom.axhline(tolerance, color="tab:red", ls="--", lw=1.2, label="tolerance")
    bottom.set_yscale("log")


def label_line(ax, x, text, **kwargs):
    """Rotated text beside (not on) the vertical line at x, near the top of ax."""
    ax.annotate(text, (x, 0.97), xycoords=ax.get_xaxis_transform(), xytext=(-3, 0), textcoords="offset points",
                rotation=90, ha="right", va="top", **kwargs)


def mark_revisions(top, bottom, revisions, events, t_range, ends):
    """Revision starts (unless an event already marks that instant), settle times, and a word on
    each revision that never settled (at the end of its time in force)."""
    several = len(revisions) > 1
    for r in revisions:
        if not r["converged"] and r["number"] in ends and t_range[0] <= ends[r["number"]] <= t_range[1]:
            bottom.text(ends[r["number"]], 0.96, (f"rev {r['number']} " if several else "") + "not settled ",
                        transform=bottom.get_xaxis_transform(), ha="right", va="top", fontsize=8, color="tab:red")
        if t_range[0] < r["t_start"] <= t_range[1] and not any(abs(e["t"] - r["t_start"]) < 1e-9 for e in events):
            for ax in (top, bottom):
                ax.axvline(r["t_start"], color="0.35", ls="-.", lw=1.0)
            label_line(top, r["t_start"], f"revision {r['number']}", fontsize=7)
        if r["settle"] is not None and t_range[0] <= r["settle"] <= t_range[1]:
            text = (f"rev {r['number']} " if several else "") + f"settled {r['settle']:.4g} s"
            for ax in (top, bottom):
                ax.axvline(r["settle"], color="tab:green", ls="--", lw=1.2)
            label_line(bottom, r["settle"], text, fontsize=7, color="darkgreen",
                       bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 1})


def plot_joints(data, arms, events, s, out_dir, written):
    """A row per arm with q1 and q2 each on its own tight scale (the paper reads bands such as
    0.950 < q2 < 1.050 off them), above the joint velocities: over the whole run and, when the
    run is long, over its first seconds, where the motion is."""
    colours, t, n = arm_colours(arms), s["t"], len(arms)
    zoomed = t[-1] - t[0] > JOINT_ZOOM_RUN_S
    height = 1.25 * n + 3.6
    fig = plt.figure(figsize=(11, height))
    grid = fig.add_gridspec(n + 1, 2, height_ratios=[1] * n + [2.4])
    first = fig.add_subplot(grid[0, 0])
    positions = [[first if k == 0 and j == 0 else fig.add_subplot(grid[k, j], sharex=first) for j in (0, 1)]
                 for k in range(n)]
    whole = fig.add_subplot(grid[n, 0] if zoomed else grid[n, :], sharex=first)
    for (q1_ax, q2_ax), a in zip(positions, arms):
        p, c = f"arm{a['id']}_", colours[a["id"]]
        for ax, key in ((q1_ax, "q1_rad"), (q2_ax, "q2_rad")):
            draw(ax, t, s[p + key], (), color=c, lw=1.4)
            tight_limits(ax, s[p + key])
            ax.tick_params(labelbottom=False)
        q1_ax.set_ylabel(arm_label(a), color=c)
    for ax in positions[-1]:  # the velocity panel below the q2 column may be a zoom: say which t this is
        ax.tick_params(labelbottom=True)
    positions[0][0].set_title("q1 [rad]")
    positions[0][1].set_title("q2 [rad]")
    velocity = [(whole, len(t))]
    if zoomed:
        velocity.append((fig.add_subplot(grid[n, 1], sharey=whole), motion_window(arms, s)))
    for ax, end in velocity:
        for a in arms:
            p, c = f"arm{a['id']}_", colours[a["id"]]
            draw(ax, t[:end], s[p + "q1_dot_rad_s"][:end], (), color=c, lw=1.3)
            draw(ax, t[:end], s[p + "q2_dot_rad_s"][:end], (), color=c, lw=1.3, ls="--")
        ax.set_xlabel("t [s]")
    whole.set_ylabel("q̇ [rad/s]")
    # a little room left of t0: the fastest q̇ is often the first step's, under the spine otherwise
    whole.set_xlim(t[0] - 0.01 * (t[-1] - t[0]), t[-1])
    if zoomed:
        early, end = velocity[1]
        early.set_xlim(t[0] - 0.01 * (t[end - 1] - t[0]), t[end - 1])
        early.set_title(f"q̇, first {t[end - 1] - t[0]:.3g} s", fontsize=9)
        whole.set_title("q̇, whole run", fontsize=9)
        mark_events((early,), events, (t[0], t[end - 1]))
    # the event text on the velocity panel: the position rows are too short to hold it
    mark_events([whole] + [ax for row in positions for ax in row], events, (t[0], t[-1]))
    handles = [Line2D([], [], color=colours[a["id"]], lw=2, label=arm_label(a)) for a in arms]
    handles += [Line2D([], [], color="k", label="q̇1"), Line2D([], [], color="k", ls="--", label="q̇2")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False)
    fig.suptitle(f"{data.get('scenario', '')}: joint positions and velocities")
    fig.tight_layout(rect=(0, 0.4 / height, 1, 1))  # 0.4 in for the legend
    save(fig, out_dir, "joints", "Joint positions and velocities", written)


def motion_window(arms, s):
    """One past the last row of the early velocity panel: 1.5 times as long as it takes every
    |q̇| to fall below MOTION_SHARE of its peak for good, within [3 s, max(3 s, 15 % of the run)]."""
    t = s["t"]
    speed = np.fmax.reduce([np.abs(s[f"arm{a['id']}_{key}"]) for a in arms
                            for key in ("q1_dot_rad_s", "q2_dot_rad_s")], axis=0)
    moving = np.flatnonzero(speed > MOTION_SHARE * np.nanmax(speed)) if np.isfinite(speed).any() else []
    settled_s = t[moving[-1]] - t[0] if len(moving) else 0.0
    longest_s = max(3.0, 0.15 * (t[-1] - t[0]))
    t_end = t[0] + min(max(3.0, 1.5 * settled_s), longest_s)
    return int(np.searchsorted(t, t_end, side="right"))


def tight_limits(ax, values):
    """y limits hugging values, at least MIN_JOINT_SPAN_RAD wide (a held joint is a line, not noise
    blown up to the panel's height), and ticks without an offset, so bands read off directly."""
    finite = values[np.isfinite(values)]
    if not finite.size:
        return
    lo, hi = float(finite.min()), float(finite.max())
    middle, half = 0.5 * (lo + hi), 0.5 * max(hi - lo, MIN_JOINT_SPAN_RAD)
    ax.set_ylim(middle - 1.08 * half, middle + 1.08 * half)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]))
    ax.ticklabel_format(axis="y", useOffset=False)


def plot_lemma(data, arms, events, s, out_dir, written):
    """One panel per PA arm (q1 and f(q2) on its own scale: arms sit radians apart) above one
    panel of q1 − f(q2) for all of them, drawn only where trajectory.csv's digits resolve it; the
    headline is the run's own maximum, computed in double by the simulation."""
    pa_arms = [a for a in arms if a["pa"]]
    colours, t = arm_colours(arms), s["t"]
    fig, axes = plt.subplots(len(pa_arms) + 1, 1, sharex=True, figsize=(10, 2.0 * len(pa_arms) + 3.6),
                             gridspec_kw={"height_ratios": [1] * len(pa_arms) + [1.6]})
    deviation, resolution, handles, resolved_any = axes[-1], 0.0, [], False
    for ax, a in zip(axes, pa_arms):
        p, c = f"arm{a['id']}_", colours[a["id"]]
        q1, f = s[p + "q1_rad"], s[p + "f_q2_rad"]
        draw(ax, t, q1, (), color=c, lw=3.5, alpha=0.35, label="q1")
        draw(ax, t, f, (), color="k", lw=1.0, ls="--", label="f(q2)")
        ax.set_ylabel(f"arm {a['id']} [rad]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
        # trajectory.csv prints q1 with %.9g: rounding moves it by at most half a unit of the 9th
        # digit, ≤ 5e-9·max(1, |q1|); series.csv prints f(q2) (from the unrounded q2) in full. A
        # smaller difference is rounding, so it is not drawn.
        bound = CSV_RESOLUTION_RAD * np.fmax(1.0, np.abs(q1))
        difference = q1 - f
        resolved = np.where(np.abs(difference) > bound, difference, np.nan)
        resolution = max(resolution, float(np.nanmax(bound)))
        exact = field(summary_arm(data, a["id"]), "lemma_deviation_max_rad", "DATA_JSON summary arms", None)
        label = f"arm {a['id']}: max |q1 − f(q2)| over the run (from the simulation, full precision): " + \
            ("not in the summary" if exact is None else f"{number(exact, 'lemma_deviation_max_rad'):.2g} rad")
        if np.isfinite(resolved).any():
            resolved_any = True
            draw(deviation, t, resolved, (), ".", ms=2.5, color=c)
        else:
            label += ";\nno sample of q1 − f(q2) exceeds it — below trajectory.csv's resolution"
        handles.append(Line2D([], [], marker=".", ms=7, ls="none", color=c, label=label))
    deviation.axhspan(-resolution, resolution, color="0.6", alpha=0.25, lw=0)
    handles.append(Patch(color="0.6", alpha=0.25,
                         label=f"trajectory.csv's resolution (≤ ±{resolution:.2g} rad): not drawn"))
    if not resolved_any:
        deviation.set_ylim(-4 * resolution, 4 * resolution)
        deviation.text(0.5, 0.5, "below trajectory.csv's resolution: q1 and f(q2) agree in every digit written there",
                       transform=deviation.transAxes, ha="center", va="center", fontsize=9, color="0.2",
                       bbox={"fc": "white", "ec": "0.6", "pad": 4})
    deviation.set_ylabel("q1 − f(q2) [rad]")
    deviation.set_xlabel("t [s]")
    deviation.set_title("q1 − f(q2), only where trajectory.csv resolves it", fontsize=9)
    deviation.legend(handles=handles, loc="upper left" if not resolved_any else "best")
    mark_events(axes, events, (t[0], t[-1]))
    axes[0].set_xlim(t[0], t[-1])
    axes[0].set_title(f"{data.get('scenario', '')}: Lemma 2.1 on the PA arms, q1 = f(q2)")
    fig.tight_layout()
    save(fig, out_dir, "lemma", "Lemma 2.1: q1 against f(q2)", written)


def plot_energy(data, events, s, out_dir, written):
    """V alone (m⁴) above the two energies in J: U = K_P·V + kinetic energy, and the kinetic energy."""
    t = s["t"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    potential = log_or_linear(top, s["potential_V"], "V [m⁴]")
    draw(top, t, potential, (), color="tab:blue", lw=1.4, label="V (formation potential)")
    top.legend(loc="upper right")
    lyapunov, kinetic = s["lyapunov_U"], s["kinetic_J"]
    has_u = bool(np.isfinite(lyapunov).any())  # U is left empty when the arms' gains differ
    scaled = log_or_linear(bottom, np.concatenate([lyapunov, kinetic]) if has_u else kinetic, "energy [J]")
    if has_u:
        draw(bottom, t, scaled[:len(t)], (), color="tab:orange", lw=1.4,
             label="U = K_P·V + kinetic (Lyapunov function)")
    draw(bottom, t, scaled[-len(t):], (), color="tab:purple", lw=1.3, label="kinetic energy")
    bottom.legend(loc="upper right")
    bottom.set_xlabel("t [s]")
    mark_events((top, bottom), events, (t[0], t[-1]))
    top.set_xlim(t[0], t[-1])
    decade_ticks((top, bottom))
    top.set_title(f"{data.get('scenario', '')}: potential, Lyapunov function and kinetic energy")
    fig.tight_layout()
    save(fig, out_dir, "energy", "Energy", written)


def decade_ticks(axes):
    """On the log y axes among axes, a label every stride-th decade and unlabelled minor ticks at
    the rest, with one stride for all of them so the panels read alike."""
    logs = [ax for ax in axes if ax.get_yscale() == "log"]
    spans = [np.log10(ax.get_ylim()) for ax in logs]
    stride = max([1] + [int(np.ceil((hi - lo) / MAX_DECADE_LABELS)) for lo, hi in spans])
    for ax, (lo, hi) in zip(logs, spans):
        decades = np.arange(np.floor(lo), np.ceil(hi) + 1)
        ax.yaxis.set_major_locator(FixedLocator(10.0 ** decades[decades % stride == 0]))
        ax.yaxis.set_minor_locator(FixedLocator(10.0 ** decades))
        ax.yaxis.set_minor_formatter(NullFormatter())


def plot_links(data, links, out_dir, written):
    names = [link["name"] for link in links]
    y = np.arange(len(links))
    fig, (share, delay) = plt.subplots(1, 2, figsize=(11, 1.4 + 0.26 * len(links)), sharey=True)
    dropped = [100.0 * link["dropped"] / link["sent"] if link["sent"] > 0 else 0.0 for link in links]
    share.barh(y, dropped, color="tab:red", height=0.7)
    share.set_xlabel("dropped [% of sent]")
    share.set_yticks(y, names)
    share.invert_yaxis()
    delay.barh(y - 0.2, [1e3 * link["delay_mean_s"] for link in links], height=0.4, color="tab:blue", label="mean")
    delay.barh(y + 0.2, [1e3 * link["delay_p99_s"] for link in links], height=0.4, color="tab:orange", label="p99")
    delay.set_xlabel("delay of delivered messages [ms]")
    delay.legend(loc="lower right")
    for ax in (share, delay):
        ax.grid(axis="y", visible=False)
        if ax.get_xlim()[1] <= 0:  # all zero (ideal links): a visible, honest empty axis
            ax.set_xlim(0, 1)
    fig.suptitle(f"{data.get('scenario', '')}: emulated links")
    fig.tight_layout()
    save(fig, out_dir, "links", "Links: losses and delays", written)


def parse_links(data):
    links = []
    for n, link in enumerate(listing(data, "links", "DATA_JSON", [])):
        where = f"DATA_JSON links[{n}]"
        links.append({"name": str(field(link, "name", where)),
                      **{k: number(field(link, k, where, 0), where) for k in
                         ("sent", "delivered", "dropped", "delay_mean_s", "delay_p99_s", "delay_max_s")}})
    return links


# ---- HTML --------------------------------------------------------------------------------------

CSS = """body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:.2em .6em;
text-align:left;font-size:90%}th{background:#f0f0f0}td.n{text-align:right;font-family:monospace}
figure{margin:1em 0}img{max-width:100%}pre{background:#f6f6f6;padding:1em;overflow-x:auto;font-size:85%}"""


def is_number(value):
    """Numbers, and the integers protobuf JSON prints as strings."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)) or \
        (isinstance(value, str) and value.lstrip("-").isdigit())


def fmt(value, digits=6):
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if is_number(value):
        return f"{float(value):.{digits}g}"
    return str(value)


def table(headers, rows):
    """An HTML table, every cell escaped; headers None for a two-column key/value table."""
    head = "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in headers) + "</tr>" if headers else ""
    body = []
    for row in rows:
        cells = (f'<td class="n">{html.escape(fmt(v))}</td>' if is_number(v) else f"<td>{html.escape(fmt(v))}</td>"
                 for v in row)
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def figures_html(out_dir, written):
    """PNGs as data URIs: one file to mail or archive; SVG inline would clash ids between figures."""
    parts = []
    for f in written:
        with open(os.path.join(out_dir, f["png"]), "rb") as png:
            encoded = base64.b64encode(png.read()).decode("ascii")
        parts.append(f'<figure><img alt="{html.escape(f["title"])}" src="data:image/png;base64,{encoded}">'
                     f"<figcaption>{html.escape(f['title'])} ({html.escape(f['svg'])} beside this page)"
                     "</figcaption></figure>")
    return "\n".join(parts)


def page(title, body):
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{CSS}</style></head><body>\n{body}\n</body></html>\n")


def run_summary_rows(data, summary):
    def get(name, default=None):
        return field(summary, name, "DATA_JSON summary", default)

    # The verdict first: "converged: no" alone does not say whether the run diverged, stalled
    # or needed more time (docs/verdicts.md); its warnings (a recorder lost, …) after it.
    verdict = get("verdict", "")
    rows = [("verdict", f"{verdict}: {get('verdict_text', '')}" if verdict else "—")]
    rows += [("verdict warning", w) for w in get("verdict_warnings", [])]
    rows += [("converged", get("converged", False)), ("settle time [s]", get("settle_time_s")),
            ("max distance error, final [m]", get("max_distance_error_m")),
            ("tolerance [m]", field(data, "tolerance_m", "DATA_JSON")),
            ("V initial [m⁴]", get("potential_initial")), ("V final [m⁴]", get("potential_final")),
            ("V non-increasing", get("potential_monotone")),
            ("steps", get("steps")), ("duration [s]", get("duration_s")),
            ("control period [s]", field(data, "control_period_s", "DATA_JSON", get("control_period_s"))),
            ("integrator", get("integrator")), ("edge terms dropped", get("edge_terms_dropped", 0))]
    if get("lyapunov_applicable", False):
        rows.append(("U non-increasing", get("lyapunov_monotone")))
    timing = get("timing", None)
    if isinstance(timing, dict):
        trip = optional(timing, "command_round_trip") or {}
        # protobuf JSON leaves out zero counts: absent means none
        rows += [("timing mode", optional(timing, "mode")), ("ticks", optional(timing, "ticks") or 0)]
        rows += [(label, optional(timing, key) or 0) for label, key in
                 (("tick overruns", "tick_overruns"), ("late commands", "late_commands"),
                  ("missing commands held", "missing_commands_held"), ("rejected samples", "rejected_samples"))]
        rows += [(f"command round trip {q} [µs]", optional(trip, f"{q}_us")) for q in ("p50", "p99", "max")]
        rows.append(("wall time [s]", optional(timing, "wall_time_s")))
    return rows


def run_html(data, revisions, events, links, out_dir, written):
    summary = field(data, "summary", "DATA_JSON")
    name, source = str(data.get("scenario", "")), str(data.get("source", ""))
    arms = listing(summary, "arms", "DATA_JSON summary", [])
    edges = listing(summary, "edges", "DATA_JSON summary", [])
    parts = [f"<h1>armada report: {html.escape(name)}</h1>",
             f"<p>source: <b>{html.escape(source)}</b>, run directory <code>{html.escape(str(data.get('run_dir', '')))}"
             "</code></p>", "<h2>Summary</h2>",
             table(None, run_summary_rows(data, summary)),
             "<h2>Formation revisions</h2>",
             table(["revision", "starts [s]", "edges", "converged", "settled at [s]"],
                   [(r["number"], r["t_start"], len(r["edges"]), r["converged"], r["settle"]) for r in revisions]),
             "<h2>Arms</h2>",
             table(["id", "actuation", "q final [rad]", "max |q1 − f(q2)| [rad]", "joint 1 failed at [s]",
                    "watchdog engagements"],
                   [(optional(a, "id"), optional(a, "actuation"), ", ".join(fmt(q) for q in optional(a, "q_final_rad") or []),
                     optional(a, "lemma_deviation_max_rad"), optional(a, "joint1_failed_at_s"),
                     optional(a, "watchdog_engagements") or 0) for a in arms]),
             "<h2>Edges (final revision)</h2>",
             table(["tail", "head", "desired [m]", "final [m]", "error [m]"],
                   [(optional(e, "tail"), optional(e, "head"), optional(e, "distance_desired_m"), optional(e, "distance_final_m"),
                     optional(e, "error_final_m") or 0.0) for e in edges])]
    if events:
        parts += ["<h2>Events</h2>", table(["t [s]", "event"], [(e["t"], e["label"]) for e in events])]
    rejections = listing(summary, "rejections", "DATA_JSON summary", [])
    if rejections:
        parts += ["<h2>Rejected samples</h2>", table(["process", "reason", "count"],
                  [(optional(r, "process"), optional(r, "reason"), optional(r, "count")) for r in rejections])]
    if links:
        parts += ["<h2>Links</h2>", table(["link", "sent", "delivered", "dropped", "delay mean [s]", "p99 [s]", "max [s]"],
                  [(link["name"], link["sent"], link["delivered"], link["dropped"], link["delay_mean_s"],
                    link["delay_p99_s"], link["delay_max_s"]) for link in links])]
    parts += ["<h2>Figures</h2>", figures_html(out_dir, written), "<h2>Scenario</h2>",
              f"<pre>{html.escape(str(data.get('scenario_text', '')))}</pre>"]
    return page(f"armada report: {name}", "\n".join(parts))


# ---- the two modes -----------------------------------------------------------------------------

def render_run(data, base_dir, out_dir):
    arms, revisions, events = parse_arms(data), parse_revisions(data), parse_events(data)
    links = parse_links(data)
    s = load_run_series(data, arms, revisions, base_dir)
    keep = [i for _, a, b in segments(s["revision"]) for i in (a, b - 1)]
    written = []
    plot_trajectories(data, arms, revisions, s, keep, out_dir, written)
    plot_distance_errors(data, revisions, events, s, out_dir, written)
    plot_joints(data, arms, events, s, out_dir, written)
    if any(a["pa"] for a in arms):
        plot_lemma(data, arms, events, s, out_dir, written)
    plot_energy(data, events, s, out_dir, written)
    if links:
        plot_links(data, links, out_dir, written)
    return written, "report.html", run_html(data, revisions, events, links, out_dir, written)


def parse_sweep_rows(results, parameters):
    rows = []
    for n, r in enumerate(listing(results, "rows", "DATA_JSON results", [])):
        where = f"DATA_JSON results rows[{n}]"
        settle = field(r, "settle_time_s", where, None)
        rows.append({"index": int(number(field(r, "index", where, 0), where)),
                     "values": number_list(field(r, "values", where), len(parameters), where),
                     "seed": int(number(field(r, "seed", where, 0), where)),
                     "status": str(field(r, "status", where, "")),
                     "settle": None if settle is None else number(settle, where),
                     "error_m": number(field(r, "max_distance_error_m", where, 0.0), where),
                     "dropped": int(number(field(r, "messages_dropped", where, 0), where)),
                     "why": str(field(r, "error", where, "")),
                     "verdict": str(field(r, "verdict", where, "")) or str(field(r, "status", where, "")),
                     "draw": int(number(field(r, "draw", where, 0), where))})
    if not rows:
        raise InputError("DATA_JSON results: no rows (has the sweep run?)")
    return rows


def cell_stats(cell_rows):
    """Converged share among runs that ran (invalid/failed points did not), and mean settle time."""
    ran = [r for r in cell_rows if r["status"] not in ("invalid", "failed")]
    settled = [r["settle"] for r in ran if r["status"] == "converged" and r["settle"] is not None]
    converged = sum(r["status"] == "converged" for r in ran)
    return {"ran": len(ran), "converged": converged, "share": converged / len(ran) if ran else np.nan,
            "settle": float(np.mean(settled)) if settled else None,
            "why": next((r["status"] for r in cell_rows if r["status"] in ("invalid", "failed")), "")}


def plot_heatmap(title, parameters, rows, out_dir, written):
    across = sorted({r["values"][0] for r in rows})
    down = sorted({r["values"][1] for r in rows}) if len(parameters) > 1 else [None]
    share = np.full((len(down), len(across)), np.nan)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.95 * len(across) + 2.5), 2.0 + 0.7 * len(down)))
    cmap = plt.get_cmap("RdYlGn").copy()
    cmap.set_bad("0.85")  # cells where nothing ran
    texts = []
    for i, v_down in enumerate(down):
        for j, v_across in enumerate(across):
            cell = [r for r in rows if r["values"][0] == v_across and (v_down is None or r["values"][1] == v_down)]
            stats = cell_stats(cell)
            share[i, j] = stats["share"]
            if not cell:
                continue
            text = (f"{stats['converged']}/{stats['ran']}\n" + (f"{stats['settle']:.3g} s" if stats["settle"] else "—")
                    if stats["ran"] else stats["why"])
            # RdYlGn is dark at both ends: white text there, black in the light middle.
            texts.append((j, i, text, "white" if stats["ran"] and not 0.2 <= stats["share"] <= 0.8 else "black"))
    image = ax.imshow(share, cmap=cmap, vmin=0, vmax=1, aspect="auto")
    for j, i, text, colour in texts:
        ax.text(j, i, text, ha="center", va="center", fontsize=9 if len(across) <= 8 else 8, color=colour)
    ax.set_xticks(range(len(across)), [f"{v:g}" for v in across])
    ax.set_xlabel(parameters[0])
    ax.set_yticks(range(len(down)), [f"{v:g}" for v in down] if len(parameters) > 1 else [""])
    ax.set_ylabel(parameters[1] if len(parameters) > 1 else "")
    ax.grid(False)
    fig.colorbar(image, ax=ax, label="share converged", fraction=0.05, pad=0.02)
    pooled = ["seeds"] + list(parameters[2:])
    ax.set_title(f"{title}\ncell: converged/ran, mean settle time (pooled over {', '.join(pooled)})", fontsize=9)
    fig.tight_layout()
    save(fig, out_dir, "heatmap", "Share of runs that converged", written)


def plot_settle_time(title, parameter, rows, out_dir, written):
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    settled = [r for r in rows if r["status"] == "converged" and r["settle"] is not None]
    top.plot([r["values"][0] for r in settled], [r["settle"] for r in settled], "o", color="tab:green",
             alpha=0.5, label="converged run")
    means = sorted({r["values"][0] for r in settled})
    top.plot(means, [np.mean([r["settle"] for r in settled if r["values"][0] == v]) for v in means], "-",
             color="tab:green", label="mean")
    top.set_ylabel("settle time [s]")
    top.legend(loc="best")
    # Diverged runs report 1e300: drawn, they would flatten every other point to the floor.
    finite = [r for r in rows if r["status"] in ("converged", "not-converged") and 0 < r["error_m"] < 1e299]
    for status, colour in (("converged", "tab:green"), ("not-converged", "tab:red")):
        picked = [r for r in finite if r["status"] == status]
        bottom.plot([r["values"][0] for r in picked], [r["error_m"] for r in picked], "o", color=colour,
                    label=status)
    bottom.set_yscale("log")
    bottom.set_ylabel("max distance error, final [m] (log scale)")
    bottom.set_xlabel(parameter)
    bottom.legend(loc="best")
    top.set_title(f"{title}: settle time and final error against {parameter}")
    fig.tight_layout()
    save(fig, out_dir, "settle_time", "Settle time and final error", written)


def plot_verdicts(title, parameters, rows, out_dir, written):
    """Per grid point, the share of runs (basin draws, seeds) of each verdict, stacked."""
    points = sorted({tuple(r["values"]) for r in rows})
    labels = [", ".join(f"{p}={v:g}" for p, v in zip(parameters, point)) for point in points]
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.55 * len(points)))
    left = np.zeros(len(points))
    known = [name for name, _ in VERDICT_COLOURS]
    for name, colour in VERDICT_COLOURS + (("other", "pink"),):
        counts = np.array([sum((r["verdict"] if r["verdict"] in known else "other") == name
                               for r in rows if tuple(r["values"]) == point) for point in points], dtype=float)
        totals = np.array([sum(tuple(r["values"]) == point for r in rows) for point in points], dtype=float)
        if not counts.any():
            continue
        share = counts / totals
        ax.barh(range(len(points)), share, left=left, color=colour, label=name, edgecolor="white", linewidth=0.5)
        for i, (c, s) in enumerate(zip(counts, share)):
            if s >= 0.06:
                ax.text(left[i] + s / 2, i, f"{int(c)}", ha="center", va="center", fontsize=8,
                        color="white" if colour in ("black", "tab:purple", "tab:red", "tab:brown", "0.45") else "black")
        left += share
    ax.set_yticks(range(len(points)), labels)
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of runs (count in the bar)")
    ax.grid(False)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.35 if len(points) < 4 else -0.12), ncol=5, fontsize=8)
    ax.set_title(f"{title}: verdict of every run, per grid point", fontsize=9)
    fig.tight_layout()
    save(fig, out_dir, "verdicts", "Verdicts per grid point (refused: starts the scenario checks refuse)", written)


def render_sweep(data, out_dir):
    results = field(data, "results", "DATA_JSON")
    parameters = [str(p) for p in listing(results, "parameters", "DATA_JSON results")]
    if not parameters:
        raise InputError("DATA_JSON results: no parameters")
    rows = parse_sweep_rows(results, parameters)
    title = str(field(data, "sweep", "DATA_JSON", field(results, "sweep", "DATA_JSON results", "sweep")))
    written = []
    plot_heatmap(title, parameters, rows, out_dir, written)
    if len(parameters) == 1:
        plot_settle_time(title, parameters[0], rows, out_dir, written)
    if any(r["verdict"] for r in rows):
        plot_verdicts(title, parameters, rows, out_dir, written)
    counts = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    body = [f"<h1>armada sweep: {html.escape(title)}</h1>",
            "<p>" + html.escape(", ".join(f"{n} {status}" for status, n in sorted(counts.items()))) + "</p>",
            "<h2>Figures</h2>", figures_html(out_dir, written), "<h2>Runs</h2>",
            table(["index"] + parameters + ["seed", "draw", "status", "verdict", "settle time [s]",
                                            "max distance error [m]", "messages dropped", "error"],
                  [[r["index"]] + r["values"] + [r["seed"], r["draw"], r["status"], r["verdict"], r["settle"], r["error_m"],
                                                 r["dropped"], r["why"]]
                   for r in rows])]
    return written, "sweep.html", page(f"armada sweep: {title}", "\n".join(body))


# ---- main --------------------------------------------------------------------------------------

class Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own would print the usage too: keep to one line
        raise InputError(message)


def write_outputs(out_dir, kind, written, html_name, html_text):
    produced = {f["name"] for f in written}
    for name in KNOWN_FIGURES:
        if name not in produced:
            for ext in (".png", ".svg"):
                path = os.path.join(out_dir, name + ext)
                if os.path.exists(path):
                    os.remove(path)
    def text_file(text):
        def write(tmp):
            with open(tmp, "w", encoding="utf-8") as f:
                f.write(text)
        return write
    written_atomically(os.path.join(out_dir, html_name), text_file(html_text))
    written_atomically(os.path.join(out_dir, "figures.json"),
                       text_file(json.dumps({"kind": kind, "html": html_name, "figures": written}, indent=1) + "\n"))


def main(argv):
    parser = Parser(prog="armada_report.py", description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("run", "sweep"))
    parser.add_argument("data_json")
    parser.add_argument("out_dir")
    try:
        args = parser.parse_args(argv)
        data = load_json(args.data_json)
        kind = field(data, "kind", args.data_json)
        if kind != args.mode:
            raise InputError(f'{args.data_json}: "kind" is {kind!r}, the mode is {args.mode!r}')
        try:
            os.makedirs(args.out_dir, exist_ok=True)
            if args.mode == "run":
                base_dir = os.path.dirname(os.path.abspath(args.data_json))
                written, html_name, text = render_run(data, base_dir, args.out_dir)
            else:
                written, html_name, text = render_sweep(data, args.out_dir)
            write_outputs(args.out_dir, args.mode, written, html_name, text)
        except OSError as e:
            raise WriteError(f"{e.filename or args.out_dir}: {e.strerror}") from None
    except InputError as e:
        print(f"armada report: error: {user_words(str(e))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WriteError as e:
        print(f"armada report: error: {e}", file=sys.stderr)
        return EXIT_RUNTIME
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
