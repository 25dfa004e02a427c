"""The study report: one self-contained HTML file (nothing fetched from elsewhere), checked in Chromium too."""

from __future__ import annotations

import base64
import io
import re
import shutil
from html.parser import HTMLParser

import pytest

from fake_study import make_study, write_policies


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for key, value in attrs:
            if key in ("src", "href", "srcset", "poster", "data") and value is not None:
                self.refs.append((tag, key, value))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = make_study(tmp_path_factory.mktemp("report"), n_trials=10)
    write_policies(folder, tasks=("flat",))
    return folder


@pytest.fixture(scope="module")
def report(study, tmp_path_factory):
    from codesign.analysis.report import write_report

    out = tmp_path_factory.mktemp("out") / "report.html"
    write_report(study, out, video_fps=2, video_size=(64, 48), n_directions=128)
    return out


@pytest.mark.slow
def test_report_is_one_file_with_no_external_references(report):
    assert [p.name for p in report.parent.iterdir()] == ["report.html"]
    text = report.read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(text)
    assert "script" not in parser.tags and "link" not in parser.tags
    assert not re.search(r"url\((?!data:)", text) and "@import" not in text
    for tag, key, value in parser.refs:
        assert value.startswith("data:") or (tag == "a" and value.startswith("#")), (tag, key, value[:80])
    anchors = {v[1:] for t, k, v in parser.refs if t == "a"}
    assert anchors <= set(re.findall(r'id="([^"]+)"', text))


@pytest.mark.slow
def test_report_embeds_figures_videos_tables_and_provenance(report, study):
    from PIL import Image

    text = report.read_text(encoding="utf-8")
    images = re.findall(r'src="data:(image/(?:png|gif));base64,([^"]+)"', text)
    kinds = [k for k, _ in images]
    assert kinds.count("image/gif") == 2  # the best and the worst trial, moving
    assert kinds.count("image/png") >= 3  # figures
    for kind, data in images:
        with Image.open(io.BytesIO(base64.b64decode(data))) as im:  # every image decodes: none is broken
            im.load()
            assert im.format == kind.split("/")[1].upper()
    for needle in ("<h1>demo</h1>", "FAKE evaluator", "codesign version", "0.1.0", "core-seconds", "study seed",
                   "wall time (all runs)", "Best and worst trials", "ranked by success_rate (maximize)",
                   "best: trial ", "worst: trial ", "correlations", "pareto front", "name: demo", "Task metrics"):
        assert needle in text, needle


@pytest.mark.slow
def test_report_without_policies_names_the_missing_files(study, tmp_path):
    from codesign.analysis.report import build_report

    bare = tmp_path / "bare"
    shutil.copytree(study, bare, ignore=shutil.ignore_patterns("policies"))
    text = build_report(bare, n_directions=64)
    assert text.count("no stored policy (") == 2 and "data:image/gif" not in text
    assert f"{bare}/policies/trial-" in text


@pytest.mark.slow
def test_report_includes_the_audit_where_there_is_one(study, tmp_path):
    import pandas as pd

    from codesign.analysis.report import build_report

    folder = tmp_path / "audited"
    shutil.copytree(study, folder)
    pd.DataFrame({"trial": [4, 5], "task": ["flat", "flat"], "n_legs": [20, 12],
                  "study_tracking_error_mps": [0.2, 0.3], "long_tracking_error_mps": [0.15, 0.31]}
                 ).to_parquet(folder / "audit.parquet")
    pd.DataFrame({"task": ["flat"], "metric": ["tracking_error_mps"], "spearman_long": [0.5]}
                 ).to_parquet(folder / "audit_summary.parquet")
    text = build_report(folder, videos=False, n_directions=64)
    assert '<h2 id="audit">Audit</h2>' in text and "audit.parquet" in text and "spearman_long" in text
    assert "long_tracking_error_mps" in text


@pytest.mark.slow
def test_report_renders_in_chromium_without_broken_images(report, tmp_path):
    import numpy as np
    from PIL import Image

    from browser import dump_dom, screenshot

    shot = screenshot(report.resolve().as_uri(), tmp_path / "shot.png", size=(1200, 2000))
    with Image.open(shot) as im:
        pixels = np.asarray(im.convert("L"), dtype=float)
    assert pixels.std() > 10 and (pixels < 128).mean() > 0.005  # text and figures, not a blank page
    # The report has no scripts; a copy with one counts the images the browser could not decode.
    probe = tmp_path / "probe.html"
    probe.write_text(report.read_text(encoding="utf-8").replace("</body>", (
        "<script>window.addEventListener('load', () => { const imgs = [...document.images];"
        " document.body.setAttribute('data-images', imgs.length);"
        " document.body.setAttribute('data-broken', imgs.filter(i => !i.complete || i.naturalWidth === 0).length);"
        " });</script></body>")), encoding="utf-8")
    dom = dump_dom(probe.resolve().as_uri(), budget_ms=5000)
    images = re.search(r'data-images="(\d+)"', dom)
    broken = re.search(r'data-broken="(\d+)"', dom)
    assert images and broken, dom[:500]
    assert int(images.group(1)) >= 5 and broken.group(1) == "0"
