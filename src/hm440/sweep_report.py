"""A study's summary: summary.md (the robustness envelope, then every case
with units), plots/ (each metric against each varied parameter, the other
varied parameters as colours, units on both axes; each metric's envelope)
and summary.html (the same as one self-contained page, like the report's)."""
from __future__ import annotations

import pathlib
import re

import numpy as np

#: a metric's unit from its name (metrics.json's keys): suffixes, then names
_SUFFIX_UNITS = [("_rel", "fraction"), ("_Nm_s", "N.m/s"), ("_Nm", "N.m"), ("_rad_s", "rad/s"),
                 ("_rpm", "rpm"), ("_mph", "mph"), ("_kJ", "kJ"), ("_J", "J"),
                 ("_m_s3", "m/s^3"), ("_rad", "rad"), ("_time", "s"), ("_s", "s")]
_NAME_UNITS = {"t0": "s", "t1": "s", "t_end": "s", "t_lock_C2": "s", "w_T": "rad/s",
               "w_CR": "rad/s", "w_V": "rad/s", "T_S": "N.m", "dT_S": "N.m/s"}
#: at most this many combinations of the other parameters get a colour each;
#: beyond, the colour is the first other parameter's value (a colour bar)
MAX_COMBOS = 12


def metric_unit(name: str) -> str:
    last = name.split(".")[-1]
    if last in _NAME_UNITS:
        return _NAME_UNITS[last]
    return next((u for suffix, u in _SUFFIX_UNITS if last.endswith(suffix)), "")


def parameter_unit(name: str) -> str:
    """The unit of a study parameter "component.variable" (the FMU's, as a
    result column's: "" for counts, flags and dimensionless ones)."""
    from .fmu.interfaces import column_units

    return column_units([name]).get(name, "")


def _label(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit else name


def _fmt(x) -> str:
    return f"{x:.6g}" if isinstance(x, (int, float)) else str(x)


def summary_markdown(rows, params, metrics, figures=()) -> str:
    """Cases, failures, each metric's quantiles over the study (the
    robustness envelope), every case, and the figures."""
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"# Study: {len(rows)} cases, {len(rows) - len(ok)} failed\n",
             "Varied: " + ", ".join(f"`{_label(p, parameter_unit(p))}`" for p in params) + "\n",
             "| metric | unit | min | 5 % | median | 95 % | max |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for m in metrics:
        v = np.array([r[m] for r in ok], dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0])
            lines.append(f"| {m} | {metric_unit(m) or '-'} | "
                         + " | ".join(f"{x:.6g}" for x in q) + " |")
    lines += ["", "## Every case", "",
              "| case | " + " | ".join(_label(p, parameter_unit(p)) for p in params) + " | "
              + " | ".join(_label(m, metric_unit(m)) for m in metrics) + " | status |",
              "|---|" + "---:|" * (len(params) + len(metrics)) + "---|"]
    for r in rows:
        lines.append(f"| `{r['case']}` | " + " | ".join(_fmt(r[p]) for p in params) + " | "
                     + " | ".join(_fmt(r[m]) for m in metrics) + f" | {r['status']} |")
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        lines += ["", "Failed cases:", ""]
        lines += [f"* `{r['case']}`: {r['error']}" for r in bad[:20]]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{f.stem}](plots/{f.name})\n" for f in figures]
    return "\n".join(lines) + "\n"


def _colours(ok, others):
    """(labels or None, colour values) of the cases by the other varied
    parameters: a label per combination when they are few, else the first
    other parameter's value."""
    if not others:
        return None, None
    combos = [tuple(r[q] for q in others) for r in ok]
    distinct = sorted(set(combos))
    if len(distinct) <= MAX_COMBOS:
        labels = [", ".join(f"{q} = {_fmt(x)}" for q, x in zip(others, c)) for c in distinct]
        return labels, [distinct.index(c) for c in combos]
    return None, [r[others[0]] for r in ok]


def study_plots(rows, params, metrics, out_dir) -> list[pathlib.Path]:
    """Each metric against each varied parameter (failed cases marked on
    the axis; the other varied parameters as colours), and the envelope:
    each metric's distribution over the study."""
    from .plots import _fig, _plt, _save

    plt = _plt()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    ok = [r for r in rows if r["status"] == "ok"]
    bad = [r for r in rows if r["status"] != "ok"]
    for m in metrics:
        m_label = _label(m, metric_unit(m))
        for p in params:
            others = [q for q in params if q != p]
            fig, ax = _fig(plt, f"{m} against {p}", m_label, xlabel=_label(p, parameter_unit(p)))
            labels, colour = _colours(ok, others)
            x, y = [r[p] for r in ok], [r[m] for r in ok]
            if labels is not None:
                cmap = plt.get_cmap("tab20" if len(labels) > 10 else "tab10")
                for k, lab in enumerate(labels):
                    sel = [i for i, c in enumerate(colour) if c == k]
                    ax.plot([x[i] for i in sel], [y[i] for i in sel], "o-", ms=4, lw=0.8,
                            color=cmap(k), label=lab)
            elif colour is not None:
                sc = ax.scatter(x, y, c=colour, s=16, cmap="viridis")
                fig.colorbar(sc, ax=ax, label=_label(others[0], parameter_unit(others[0])))
                ax.plot([], [], "o", ms=4, color="grey", label="completed")
            else:
                ax.plot(x, y, "o", ms=4, label="completed")
            for i, r in enumerate(bad):
                ax.axvline(r[p], color="red", lw=0.6, alpha=0.5,
                           label="failed case" if i == 0 else None)
            ax.legend(fontsize=6)
            files.append(_save(fig, out / f"{_safe(m)}__{_safe(p)}.png"))
        v = np.array([r[m] for r in ok], dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            fig, ax = _fig(plt, f"envelope of {m} over {len(v)} cases", m_label, xlabel="")
            ax.boxplot(v, whis=(5, 95))
            ax.set_xticks([1], [f"{m} (whiskers 5-95 %)"])
            files.append(_save(fig, out / f"envelope__{_safe(m)}.png"))
    return files


def write_html(out: pathlib.Path, text: str) -> pathlib.Path:
    """summary.html: summary.md's text as one page, the plots inline."""
    from .report_html import render

    title = re.match(r"# (.*)", text)
    page = render(text, out, title=title.group(1) if title else "Study")
    path = out / "summary.html"
    path.write_text(page, encoding="utf-8")
    return path


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
