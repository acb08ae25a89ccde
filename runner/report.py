"""A static HTML report of a pipeline's results: ``outputs/report/index.html``.

The engine knows nothing about motion. It writes the page frame, the last run's summary
(what ran, was cached, failed and why) and, for every stage, the scalar values of each
item's ``metrics.json`` (and other small JSON summaries) as a table, its PNG figures and
MP4 videos. Domain packages add their own sections on top through **report extensions**:

* the ``REPORT`` list (``"module"`` names) of the built-in stage package (``stages``);
* entry points of the group ``runner.report`` of installed distributions.

An extension is a module (or any object) with ``sections(ctx: ReportContext) ->
list[Section]`` and, optionally, ``unit(key: str) -> str`` (the unit of a metric key, shown
in the generic tables' headers). It may write extra pages and assets under
``ctx.report_dir``; every link must stay relative so the report works from ``file://``.
A failing extension is shown as a failed section with its one-line error; the rest of
the report is still written.
"""

from __future__ import annotations

import html
import importlib
import importlib.metadata
import importlib.util
import json
import os
import re
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from runner.plugins import BUILTIN_PACKAGE

LAST_RUN = ".runner/last_run.json"
SKIPPED = re.compile(r"upstream (\S+@\S+) failed")  # the scheduler's reason for a skipped task
EXTENSION_GROUP = "runner.report"
TABLE_FILES = ("metrics.json", "summary.json", "scores.json")
MAX_COLUMNS = 24
MAX_IMAGES_PER_ITEM = 6
MAX_ITEMS = 200  # per stage in tables: a batch of 10,000 clips needs a summary, not a page per clip
MAX_MEDIA = 36  # figures and videos per stage

CSS = """
body{font-family:system-ui,sans-serif;margin:1.2rem 2rem;max-width:1400px;color:#222}
h1{font-size:1.5rem;margin:.2rem 0 .6rem}
h2{font-size:1.2rem;border-bottom:1px solid #ccc;padding-bottom:.2rem;margin-top:2rem}
h3{font-size:1rem;margin:1.2rem 0 .4rem}
table{border-collapse:collapse;font-size:.82rem;margin:.5rem 0;display:block;overflow-x:auto;max-width:100%}
th,td{border:1px solid #ddd;padding:.25rem .5rem;text-align:right;white-space:nowrap}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}
.ran{color:#0a6}.cached{color:#666}.failed{color:#c00;font-weight:bold}.skipped{color:#a60}
.gallery{display:flex;flex-wrap:wrap;gap:.8rem}.gallery figure{margin:0;max-width:460px}
.gallery img,.gallery video{max-width:460px;border:1px solid #ddd}
figcaption{font-size:.75rem;color:#555}
.error{font-family:monospace;font-size:.8rem;white-space:pre-wrap}
details>summary{cursor:pointer;font-weight:600;margin:.6rem 0}
nav.toc{font-size:.85rem;color:#555}nav.toc a{margin-right:.8rem}
"""


@dataclass(frozen=True)
class StageInfo:
    """One stage of the pipeline as written: its type, version, params and inputs."""

    name: str
    uses: str
    version: str
    params: dict[str, Any]
    input: tuple[str, ...]
    side_inputs: dict[str, str]


@dataclass(frozen=True)
class Section:
    """A block of the index page written by an extension.

    ``covers``: stages this section summarises; their generic tables are folded away
    under "All stage outputs" instead of shown open."""

    title: str
    html: str
    anchor: str
    covers: tuple[str, ...] = ()


@dataclass
class ReportContext:
    """What an extension may read: the outputs, the pipeline's stages and the last run."""

    outputs_dir: Path
    report_dir: Path
    pipeline_name: str
    stages: dict[str, StageInfo]  # in dependency order
    tasks: list[dict[str, Any]]  # the last run's tasks (``--summary-json`` rows)
    run_ok: bool | None = None
    root: Path = Path(".")  # the pipeline file's folder
    datasets: frozenset[str] = frozenset()
    task_inputs: Callable[[str, str], dict[str, Path]] = lambda stage, item: {}
    task_key_parts: Callable[[str, str], tuple[str, dict] | None] = lambda stage, item: None
    _status: dict[tuple[str, str], tuple[str, str]] = field(
        default_factory=dict, init=False, repr=False
    )

    def __post_init__(self) -> None:
        self._status = {
            (t["stage"], t["item"]): (t["status"], t.get("error") or "") for t in self.tasks
        }

    def item_dir(self, stage: str, item: str) -> Path:
        return self.outputs_dir / stage / item

    def items(self, stage: str) -> list[str]:
        """Item ids with an output folder under ``outputs/<stage>/``, sorted."""
        folder = self.outputs_dir / stage
        if not folder.is_dir():
            return []
        return sorted(
            n for n in os.listdir(folder) if not n.startswith(".") and (folder / n).is_dir()
        )

    def status(self, stage: str, item: str) -> tuple[str, str] | None:
        """(status, error) of the last run's task: ran / cached / failed / skipped."""
        return self._status.get((stage, item))

    def failure(self, stage: str, item: str) -> str | None:
        """The error when the last run's task failed; for a skipped task, the error of the
        failed task upstream that caused it (``upstream S@I failed: <its error>``)."""
        status, error = self._status.get((stage, item), ("", ""))
        if status not in ("failed", "skipped"):
            return None
        for _ in range(len(self._status)):  # follow "upstream stage@item failed" to its root
            match = SKIPPED.fullmatch(error)
            if status != "skipped" or not match:
                break
            up = tuple(match.group(1).split("@", 1))
            if up not in self._status:
                break
            status, root_error = self._status[up]
            error = (
                root_error
                if SKIPPED.fullmatch(root_error)
                else f"upstream {match.group(1)} failed: {root_error}"
            )
        return error or status

    def failed_items(self, stage: str) -> list[str]:
        """Items whose task failed or was skipped in the last run (they have no outputs)."""
        return sorted(
            i
            for (s, i), (st, _) in self._status.items()
            if s == stage and st in ("failed", "skipped")
        )

    def rel(self, path: Path, page_dir: Path | None = None) -> str:
        """A relative link from ``page_dir`` (default: the report folder) to ``path``."""
        return os.path.relpath(path, page_dir or self.report_dir).replace(os.sep, "/")

    def read_json(self, path: Path) -> Any:
        return read_json(path)


def write_report(ctx: ReportContext) -> Path:
    """Write ``outputs/report/index.html`` from what is in ``outputs/`` now."""
    ctx.report_dir.mkdir(parents=True, exist_ok=True)
    extensions = load_extensions()
    sections: list[Section] = []
    for name, ext in extensions:
        sections += _extension_sections(name, ext, ctx)
    unit = _unit_lookup([ext for _, ext in extensions])
    covered = {s for section in sections for s in section.covers}
    stage_parts = [
        (stage, _stage_section(stage, ctx.outputs_dir / stage, ctx.report_dir, unit))
        for stage in ctx.stages
        if (ctx.outputs_dir / stage).is_dir()
    ]
    toc = "".join(
        f"<a href='#{html.escape(s.anchor)}'>{html.escape(s.title)}</a>" for s in sections
    )
    parts = [
        f"<h1>Pipeline report: {html.escape(ctx.pipeline_name)}</h1>",
        f"<nav class='toc'>{toc}<a href='#last-run'>last run</a><a href='#stages'>all stage outputs</a></nav>",
    ]
    parts += [f"<section id='{html.escape(s.anchor)}'>{s.html}</section>" for s in sections]
    parts.append(f"<section id='last-run'>{_summary(ctx.tasks, ctx.run_ok)}</section>")
    parts.append("<section id='stages'><h2>All stage outputs</h2>")
    for stage, body in stage_parts:
        if stage in covered:
            parts.append(f"<details><summary>{html.escape(stage)}</summary>{body}</details>")
        else:
            parts.append(f"<h3 class='stage'>{html.escape(stage)}</h3>{body}")
    parts.append("</section>")
    page = (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width,initial-scale=1'>"
        f"<title>{html.escape(ctx.pipeline_name)} report</title><style>{CSS}</style></head>"
        f"<body>{''.join(parts)}</body></html>\n"
    )
    path = ctx.report_dir / "index.html"
    write_atomic(path, page)
    return path


LINK = re.compile(r"""(?:src|href)=['"]([^'"#?]+)""")


def write_bundle(report_dir: Path, outputs_dir: Path, zip_path: Path) -> tuple[int, int]:
    """Zip the report with every file its pages link to, paths relative to ``outputs/``,
    so that the unzipped folder opens offline like the original. Returns (files, bytes)."""
    import zipfile

    files = {
        p.resolve(): p for p in report_dir.rglob("*") if p.is_file() and not p.name.startswith(".")
    }
    for page in report_dir.rglob("*.html"):
        for ref in LINK.findall(page.read_text(encoding="utf-8")):
            if ref.startswith(("http:", "https:", "data:", "/", "file:")):
                continue
            target = page.parent / ref
            if target.is_file():
                files.setdefault(target.resolve(), target)
    outputs = outputs_dir.resolve()
    tmp = zip_path.with_name(f".{zip_path.name}.{os.getpid()}.tmp")
    total = 0
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for real, shown in sorted(files.items(), key=lambda kv: str(kv[1])):
            rel = os.path.relpath(os.path.abspath(shown), outputs)
            if rel.startswith(".."):
                continue  # a link outside outputs/: not ours to ship
            compress = (
                zipfile.ZIP_STORED if real.suffix in (".mp4", ".png") else zipfile.ZIP_DEFLATED
            )
            z.write(real, f"outputs/{rel}", compress_type=compress)
            total += real.stat().st_size
    os.replace(tmp, zip_path)
    return len(files), total


def write_atomic(path: Path, text: str) -> None:
    """Write a text file through a temp file and a rename: a reader never sees half of it,
    and two runs writing the same file at once each rename their own temp file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def load_extensions() -> list[tuple[str, Any]]:
    """Every report extension: the built-in package's ``REPORT`` list, then entry points."""
    names: list[tuple[str, str]] = []
    if importlib.util.find_spec(BUILTIN_PACKAGE) is not None:  # absent when the engine runs alone
        package = importlib.import_module(BUILTIN_PACKAGE)
        names += [(n, n) for n in getattr(package, "REPORT", ())]
    for ep in importlib.metadata.entry_points(group=EXTENSION_GROUP):
        names.append((ep.name, ep.value))
    out = []
    for name, target in names:
        module, _, attr = target.partition(":")
        try:
            obj = importlib.import_module(module.strip())
            out.append((name, getattr(obj, attr.strip()) if attr else obj))
        except Exception as exc:  # a broken extension must not cost the user the whole report
            out.append((name, _Broken(f"importing {target} failed: {type(exc).__name__}: {exc}")))
    return out


class _Broken:
    def __init__(self, error: str) -> None:
        self.error = error

    def sections(self, ctx: ReportContext) -> list[Section]:
        raise RuntimeError(self.error)


def _extension_sections(name: str, ext: Any, ctx: ReportContext) -> list[Section]:
    try:
        return list(ext.sections(ctx))
    except Exception as exc:  # shown in the page and on stderr; the generic report still works
        line = f"{type(exc).__name__}: {exc}".splitlines()[0]
        print(f"report: extension {name} failed: {line}", file=sys.stderr)
        return [
            Section(
                f"{name} (failed)",
                f"<h2>{html.escape(name)}</h2><p class='failed'>This report extension failed:"
                f" <span class='error'>{html.escape(line)}</span></p>",
                f"ext-{name}",
            )
        ]


def _unit_lookup(extensions: list[Any]) -> Callable[[str], str]:
    funcs = [ext.unit for ext in extensions if callable(getattr(ext, "unit", None))]

    def unit(key: str) -> str:
        for f in funcs:
            try:
                found = f(key)
            except Exception:  # a unit is a label: never worth losing the table for
                found = ""
            if found:
                return found
        return ""

    return unit


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _summary(tasks: list[dict], ok: bool | None) -> str:
    if not tasks:
        return "<h2>Last run</h2><p>No run recorded yet: <code>runner run</code> writes the summary.</p>"
    per_stage: dict[str, Counter] = {}
    seconds: Counter = Counter()
    for t in tasks:
        per_stage.setdefault(t["stage"], Counter())[t["status"]] += 1
        seconds[t["stage"]] += t.get("seconds") or 0.0
    state = "succeeded" if ok else "had failures"
    rows = "".join(
        f"<tr><td>{html.escape(s)}</td>"
        + "".join(
            f"<td class='{k if c[k] else ''}'>{c[k]}</td>"
            for k in ("ran", "cached", "failed", "skipped")
        )
        + f"<td>{seconds[s]:.2f}</td></tr>"
        for s, c in per_stage.items()
    )
    out = [
        f"<h2>Last run</h2><p>The last run {state}: {len(tasks)} tasks.</p>",
        "<table><tr><th>stage</th><th>ran</th><th>cached</th><th>failed</th><th>skipped</th>"
        f"<th>time (s)</th></tr>{rows}</table>",
    ]
    problems = [t for t in tasks if t["status"] in ("failed", "skipped") and t.get("error")]
    if problems:
        out.append(
            "<h3>Failed and skipped tasks</h3><table><tr><th>task</th><th>status</th><th>why</th></tr>"
        )
        out += [
            f"<tr><td>{html.escape(t['stage'])}@{html.escape(t['item'])}</td>"
            f"<td class='{t['status']}'>{t['status']}</td>"
            f"<td class='error' style='text-align:left'>{html.escape(t['error'])}</td></tr>"
            for t in problems
        ]
        out.append("</table>")
    return "".join(out)


def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """Scalar leaves of nested JSON as ``a.b.c`` keys (lists are left out)."""
    out: dict[str, Any] = {}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(data, (int, float, str, bool)) or data is None:
        out[prefix[:-1]] = data
    return out


def fmt(value: Any) -> str:
    """A JSON scalar as escaped text: floats to 4 significant digits."""
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value))


def _stage_section(stage: str, folder: Path, report_dir: Path, unit: Callable[[str], str]) -> str:
    names = sorted(n for n in os.listdir(folder) if not n.startswith("."))
    items = [folder / n for n in names[:MAX_ITEMS] if (folder / n).is_dir()]
    more = (
        f" (the first {len(items)} shown; all are in {html.escape(stage)}/)"
        if len(names) > len(items)
        else ""
    )
    out = [f"<p>{len(names)} item(s){more}.</p>"]
    for name in TABLE_FILES:
        rows = {
            item.name: flatten(read_json(item / name)) for item in items if (item / name).is_file()
        }
        rows = {k: v for k, v in rows.items() if v}
        if rows:
            out.append(_table(name, rows, unit))
    media: list[str] = []
    for item in items:
        if len(media) >= MAX_MEDIA:
            break
        files = sorted(p for p in item.iterdir() if p.suffix in (".png", ".mp4"))
        for p in [f for f in files if f.suffix == ".mp4"] + [
            f for f in files if f.suffix == ".png"
        ][:MAX_IMAGES_PER_ITEM]:
            rel = html.escape(os.path.relpath(p, report_dir))
            caption = f"<figcaption>{html.escape(item.name)} / {html.escape(p.name)}</figcaption>"
            if p.suffix == ".mp4":
                media.append(
                    f"<figure><video controls preload='metadata' src='{rel}'></video>{caption}</figure>"
                )
            else:
                media.append(
                    f"<figure><a href='{rel}'><img loading='lazy' src='{rel}' alt='{html.escape(p.stem)}'></a>{caption}</figure>"
                )
    if media:
        out.append(f"<div class='gallery'>{''.join(media)}</div>")
    return "".join(out)


def _table(name: str, rows: dict[str, dict[str, Any]], unit: Callable[[str], str]) -> str:
    columns: list[str] = []
    for values in rows.values():
        columns += [k for k in values if k not in columns]
    # headline numbers first: top-level numbers and flags, then nested ones, text last
    order = {c: i for i, c in enumerate(columns)}

    def rank(col: str) -> tuple[int, int]:
        sample = next((v[col] for v in rows.values() if col in v), None)
        return (2 if isinstance(sample, str) else int("." in col), order[col])

    columns = sorted(columns, key=rank)
    shown = columns[:MAX_COLUMNS]
    more = (
        f" ({len(columns) - len(shown)} more columns in the files)"
        if len(columns) > len(shown)
        else ""
    )
    head = "".join(f"<th>{html.escape(_with_unit(c, unit(c)))}</th>" for c in shown)
    body = "".join(
        f"<tr><td>{html.escape(item)}</td>"
        + "".join(f"<td>{fmt(v.get(c, ''))}</td>" for c in shown)
        + "</tr>"
        for item, v in rows.items()
    )
    return f"<h3>{html.escape(name)}{more}</h3><table><tr><th>item</th>{head}</tr>{body}</table>"


def _with_unit(column: str, unit: str) -> str:
    return f"{column} ({unit})" if unit else column
