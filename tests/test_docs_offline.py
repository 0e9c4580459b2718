"""The built documentation works offline: its maths renderer is bundled, no page loads a CDN.

`.ci/run` builds the docs (docs/build.sh) before the tests, so in CI this test always has the
HTML to read; elsewhere it skips with a line saying how to build them.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

HTML = Path(__file__).resolve().parents[1] / "docs" / "build" / "html"
REMOTE = re.compile(r"""<(?:script|link)[^>]+(?:src|href)=["'](?:https?:)?//[^"']+["']""")


@pytest.mark.skipif(not (HTML / "index.html").exists(),
                    reason="docs not built: bash docs/build.sh (CI builds them first)")
def test_docs_render_maths_offline():
    assert (HTML / "_static" / "mathjax" / "tex-chtml.js").is_file()
    pages = sorted(HTML.rglob("*.html"))
    with_maths = 0
    for page in pages:
        text = page.read_text(encoding="utf-8", errors="replace")
        remote = REMOTE.findall(text)
        assert not remote, f"{page.relative_to(HTML)} loads {remote[0]}"
        if "mathjax" in text.lower():
            assert "_static/mathjax/tex-chtml.js" in text, page
            with_maths += 1
    assert with_maths >= 5  # the index, the notes and the guide pages carry maths
