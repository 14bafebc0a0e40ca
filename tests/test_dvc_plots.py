"""``dvc plots show`` on the project's own dvc.yaml and .dvc/config: the page it
writes renders with no network (no script loaded from a URL: Vega, Vega-Lite and
Vega-Embed are inlined by .dvc/plots/page.html) and draws each figure once (no
figure both as a Vega chart and as its PNG). Runs DVC on a copy of the
declarations with small plot files standing in for the pipeline's."""

from __future__ import annotations

import base64
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
# a 1x1 PNG
PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="
)


class Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.script_src: list[str] = []
        self.inline_scripts: list[str] = []
        self.divs: list[str] = []
        self.images: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "script":
            self._in_script = True
            if a.get("src"):
                self.script_src.append(a["src"] or "")
        elif tag == "div" and a.get("id"):
            self.divs.append(a["id"] or "")
        elif tag == "img":
            self.images.append(a.get("src") or "")

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._in_script = False

    def handle_data(self, data: str) -> None:
        if self._in_script:
            self.inline_scripts.append(data)


def _declared() -> tuple[dict[str, dict], list[str]]:
    """The top-level data-series plots (id -> definition) and every image path declared."""
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    series: dict[str, dict] = {}
    images: list[str] = []
    for entry in dvc.get("plots", []):
        if isinstance(entry, str):
            images.append(entry)
        else:
            (name, spec), = entry.items()
            series[name] = spec
    for stage in dvc["stages"].values():
        libraries = params["model"]["libraries"] if "matrix" in stage else [None]
        for library in libraries:
            for entry in stage.get("plots", []):
                path = entry if isinstance(entry, str) else next(iter(entry))
                path = path.replace("${item.library}", str(library))
                assert path.endswith(".png"), f"{path}: a stage-level data plot; declare it at the top level"
                images.append(path)
    return series, images


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> tuple[Page, str, dict[str, dict], list[str]]:
    dvc = shutil.which("dvc") or str(Path(sys.executable).with_name("dvc"))
    root = tmp_path_factory.mktemp("plots")
    series, images = _declared()
    subprocess.run([dvc, "init", "--no-scm", "-q"], cwd=root, check=True)
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(ROOT / name, root / name)
    shutil.copy(ROOT / ".dvc" / "config", root / ".dvc" / "config")
    (root / ".dvc" / "plots").mkdir(exist_ok=True)
    shutil.copy(ROOT / ".dvc" / "plots" / "page.html", root / ".dvc" / "plots" / "page.html")
    for spec in series.values():
        x = spec["x"]
        for path, ys in spec["y"].items():
            ys = [ys] if isinstance(ys, str) else ys
            target = root / path
            target.parent.mkdir(parents=True, exist_ok=True)
            if path.endswith(".csv"):
                target.write_text(",".join([x, *ys]) + "\n" + "\n".join(",".join([str(i)] + ["0.5"] * len(ys)) for i in range(3)) + "\n")
            else:
                rows = [{x: i / 2, **{y: i / 2 for y in ys}} for i in range(3)]
                target.write_text(yaml.safe_dump(rows) if path.endswith((".yaml", ".yml")) else __import__("json").dumps(rows))
    for path in images:
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_bytes(PNG)
    done = subprocess.run([dvc, "plots", "show", "-o", "out"], cwd=root, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    html = (root / "out" / "index.html").read_text()
    parsed = Page()
    parsed.feed(html)
    return parsed, html, series, images


def test_plots_page_loads_no_script_from_the_network(page: tuple[Page, str, dict, list]) -> None:
    parsed, html, _, _ = page
    assert parsed.script_src == []  # no <script src=...>, from a CDN or anywhere
    assert "cdn.jsdelivr.net" not in html
    inline = "\n".join(parsed.inline_scripts)
    for library in ("vega 5", "vega-lite 5", "vega-embed 6"):
        assert f"/* {library}" in inline, library  # inlined, so the charts draw offline
    assert "vegaEmbed(" in inline


def test_every_figure_is_drawn_once(page: tuple[Page, str, dict, list]) -> None:
    parsed, _, series, images = page
    # one Vega chart per top-level data plot, each id once
    vega = [d for d in parsed.divs if d in {n.replace(" ", "_") for n in series} or d in series]
    assert len(parsed.divs) == len(set(parsed.divs))
    assert len(vega) == len(series), (parsed.divs, list(series))
    # every declared image once, and none that a chart already draws
    # (DVC copies each image to static/, named by revision and path)
    shown = [Path(src).name.removeprefix("workspace_") for src in parsed.images]
    assert sorted(shown) == sorted({p.replace("/", "_") for p in images}) and len(shown) == len(set(shown))
    assert not any(name.endswith(("_learning_curves.png", "roc.png")) for name in shown)


def test_every_output_survives_a_failed_run() -> None:
    """DVC deletes a stage's outputs before running it unless they persist; the stages write
    atomically, so a refused run (a bad -S value, a broken recording) leaves the last good
    reports, data and models in place."""
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    for name, stage in dvc["stages"].items():
        for kind in ("outs", "metrics", "plots"):
            for entry in stage.get(kind, []):
                path, props = (entry, {}) if isinstance(entry, str) else next(iter(entry.items()))
                assert props.get("persist") is True, f"{name}: {path} is removed before the stage runs"


def test_dvc_keeps_a_persistent_output_when_the_stage_fails(tmp_path: Path) -> None:
    dvc = shutil.which("dvc") or str(Path(sys.executable).with_name("dvc"))
    subprocess.run([dvc, "init", "--no-scm", "-q"], cwd=tmp_path, check=True)
    (tmp_path / "report.json").write_text('{"good": 1}\n')
    (tmp_path / "dvc.yaml").write_text(
        "stages:\n  s:\n    cmd: python -c \"import sys; sys.exit(2)\"\n"
        "    outs:\n      - report.json:\n          cache: false\n          persist: true\n"
    )
    done = subprocess.run([dvc, "repro", "-q"], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode != 0
    assert (tmp_path / "report.json").read_text() == '{"good": 1}\n'
