"""Write .dvc/plots/page.html, the page `dvc plots show` fills (.dvc/config:
plots.html_template), with Vega, Vega-Lite and Vega-Embed inlined, so that the
plots render on a machine with no network (DVC's own page loads them from a CDN).

The three libraries are BSD-3-Clause; their licences are copied into the page.
The versions are those DVC's own page names (dvc_render.vega.VegaRenderer.SCRIPTS).
To rebuild (needs npm, once, by a maintainer; the page is committed):

    cd "$(mktemp -d)" && npm pack vega@5.20.2 vega-lite@5.2.0 vega-embed@6.18.2
    python scripts/build_plots_page.py THAT_FOLDER
"""

from __future__ import annotations

import sys
import tarfile
from pathlib import Path

PACKAGES = (("vega", "5.20.2"), ("vega-lite", "5.2.0"), ("vega-embed", "6.18.2"))
TARGET = Path(__file__).resolve().parents[1] / ".dvc" / "plots" / "page.html"
# dvc_render.html fills these three; {scripts} is left out on purpose (it is where DVC puts the CDN tags)
PLACEHOLDERS = ("{plot_divs}", "{refresh_tag}", "{scripts}")


def _read(tgz: Path, member: str) -> str:
    with tarfile.open(tgz) as tar:
        f = tar.extractfile(f"package/{member}")
        if f is None:
            raise SystemExit(f"{tgz}: no package/{member}")
        return f.read().decode("utf-8")


def build(folder: Path) -> str:
    licences, scripts = [], []
    for name, version in PACKAGES:
        tgz = folder / f"{name}-{version}.tgz"
        if not tgz.exists():
            raise SystemExit(f"{tgz}: not found; run 'npm pack {name}@{version}' in {folder}")
        js = _read(tgz, f"build/{name}.min.js")
        for bad in ("</script", *PLACEHOLDERS):
            if bad in js:
                raise SystemExit(f"{tgz}: build/{name}.min.js contains {bad!r}; it cannot be inlined as is")
        licences.append(f"{name} {version} (https://www.npmjs.com/package/{name}):\n\n{_read(tgz, 'LICENSE').strip()}")
        scripts.append(f'<script type="text/javascript">/* {name} {version} */\n{js}\n</script>')
    notice = "\n\n".join(licences).replace("--", "- -")  # no "--" inside an HTML comment
    return (
        "<!DOCTYPE html>\n<html>\n<head>\n    {refresh_tag}\n    <meta charset=\"utf-8\">\n    <title>DVC Plot</title>\n"
        f"<!-- Written by scripts/build_plots_page.py. Inlined below, under these licences:\n\n{notice}\n-->\n"
        + "\n".join(scripts)
        + "\n    <style>\n        table {\n            border-spacing: 15px;\n        }\n    </style>\n"
        "</head>\n<body>\n    {plot_divs}\n</body>\n</html>\n"
    )


def main() -> None:
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    TARGET.parent.mkdir(parents=True, exist_ok=True)
    TARGET.write_text(build(Path(sys.argv[1])), encoding="utf-8")
    print(f"wrote {TARGET} ({TARGET.stat().st_size // 1024} KiB)")


if __name__ == "__main__":
    main()
