"""The HTML report is a web page: opened in a real browser (Debian's headless chromium), every figure loads
and nothing errors.

The report is written from synthetic stores (two algorithms x three seeds, no flights: the figures
are drawn without traces, as for a store whose run folders were removed) and opened from a file://
URL with a fresh profile. Every image must be complete with a natural size above 0 (the five figures
of report.FIGURES, embedded as data: URIs), and no console error, uncaught exception, error log
entry or failed load may occur. A page that errors is caught too: the same check on a page with a
broken image and a script error must see both. Skipped, saying why, where chromium is not
installed (.ci/run installs it: apt-get install chromium).
"""
from __future__ import annotations

import pytest

from harness.analysis import report
from harness.model import Command, Evaluation, Input, Mission, MissionItem, RunResult, Status
from harness.campaigns.store import Store
from tests.browser import Browser, chromium

pytestmark = pytest.mark.skipif(chromium() is None, reason="chromium is not installed (.ci/run installs it: "
                                                           "apt-get install -y --no-install-recommends chromium)")


def _ok(mah: float) -> RunResult:
    return RunResult(status=Status.OK, consumed_mah=mah, per_item_mah=[mah / 3] * 3, controller="builtin:x")


@pytest.fixture(scope="module")
def page_of_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("browser")
    inp = Input(Mission((MissionItem(Command.TAKEOFF, 40.4222, -86.9322, 10.0),
                         MissionItem(Command.WAYPOINT, 40.4223, -86.9321, 12.0, param1=1.0), MissionItem(Command.LAND))))
    dbs = []
    for alg, base in (("random", 0.30), ("tpe", 0.40)):
        db = d / f"{alg}.db"
        with Store(db) as st:
            for seed in (1, 2, 3):
                c = st.create_campaign(f"paper-{alg}-seed{seed}", "", alg, seed)
                for i in range(12):
                    st.add_evaluation(c.id, i, Evaluation(inp, _ok(100.0), _ok(100.0 * (1 + base * (i + seed) / 14))))
        dbs.append(db)
    res = report.write_report(dbs, d / "report", dpi=60)
    with Browser() as b:
        yield res, b.open(res.html.resolve().as_uri())


def test_every_figure_of_the_html_report_loads_in_chromium(page_of_report):
    res, page = page_of_report
    assert page.title == "cpsdiff report" and page.tables >= 5
    assert len(page.images) == len(res.figures) == len(report.FIGURES)
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,"), img
        assert img["complete"] and img["naturalWidth"] > 0 and img["naturalHeight"] > 0, img


def test_nothing_errors_in_the_console(page_of_report):
    _res, page = page_of_report
    assert page.errors == []


def test_the_check_sees_a_broken_image_and_a_script_error(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><head><title>bad</title></head><body>"
                   "<img src='data:image/png;base64,iVBORw0KGgo='><img src='missing.png'>"
                   "<script>console.error('boom'); undefinedFunction();</script></body></html>")
    with Browser() as b:
        page = b.open(bad.as_uri())
    assert [i["naturalWidth"] for i in page.images] == [0, 0]
    assert any("boom" in e for e in page.errors) and any("undefinedFunction" in e for e in page.errors)
    assert any(e.startswith("load failed") for e in page.errors)
