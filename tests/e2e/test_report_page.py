"""The report of a failing run, as its readers meet it (issue 17, items 11-13).

One narrow run against a faulty reference whose servo bit never rises
(``servo_bit_missing``, ``--rules COMMON.SERVO.2``: the evidence is a state
bit that never changed and nothing moves) writes report.html and a
certification package. Then:

- headless Chromium lays the page out at a narrow and a wide window: no word
  of a header value is broken across lines, and each value but the target's
  references stays on one line;
- the failing card holds its plot (an ``<svg>``), the state bits panel;
  two more faults (a linear motion run as PTP, an inverted gripper) show
  MID.LIN.3's ideal line and MID.GRIP.1's gripper axis in their cards;
- ``jara-conform verify-package`` on the package unpacked and re-tarred with
  its directory entries says intact (exit 0); with one file changed it names
  exactly that file (exit 1); with one file added it names it as added.

Skipped with its reason where Debian's chromium is absent (the browser test
only), as in test_reports.py.
"""

from __future__ import annotations

import html
import json
import re
import subprocess
import tarfile
from pathlib import Path

import pytest
from conftest import TIMEOUT_SCALE
from test_reports import BROWSER_TIMEOUT_S, CHROMIUM_FLAGS, _chromium, jara_conform

FAULT = "servo_bit_missing"
RULE = "COMMON.SERVO.2"
PACKAGE = "certification-package.tar.gz"
ROOT = "jara-certification"
# Window widths (px): a half-screen window, where the header has two
# columns, and a wide one, where it has four.
WINDOW_WIDTHS = (600, 1400)
WINDOW_HEIGHT = 2000
# Counts, for each header value (``.facts dd``), the words that render in
# more than one box (broken across lines) and the lines the value takes. A
# reference (``.ref``: an IOR or corbaloc, one long token) may break.
MEASURE_JS = r"""
(function () {
  function lines(rects) {
    rects = rects.filter(function (r) { return r.width > 0; })
                 .sort(function (a, b) { return a.top - b.top; });
    var count = 0, bottom = -1e9;
    rects.forEach(function (r) {
      if (r.top >= bottom - 2) { count += 1; bottom = r.bottom; }
      else { bottom = Math.max(bottom, r.bottom); }
    });
    return count;
  }
  var out = [];
  document.querySelectorAll(".facts dd").forEach(function (dd) {
    var broken = [];
    var walker = document.createTreeWalker(dd, NodeFilter.SHOW_TEXT);
    var node;
    while ((node = walker.nextNode())) {
      if (node.parentElement.closest(".ref")) continue;
      var re = /\S+/g, m;
      while ((m = re.exec(node.data))) {
        var range = document.createRange();
        range.setStart(node, m.index);
        range.setEnd(node, m.index + m[0].length);
        if (lines(Array.from(range.getClientRects())) > 1) broken.push(m[0]);
      }
    }
    var all = document.createRange();
    all.selectNodeContents(dd);
    out.push({id: dd.id, text: dd.textContent.trim(), broken: broken,
              lines: lines(Array.from(all.getClientRects())),
              breaks: dd.querySelectorAll("br").length});
  });
  var pre = document.createElement("pre");
  pre.id = "measured";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
"""


@pytest.fixture(scope="module")
def failing_run(
    serve_module, tmp_path_factory
) -> tuple[subprocess.CompletedProcess, Path]:
    arm = serve_module("--fault", FAULT)
    folder = tmp_path_factory.mktemp("failing-run")
    done = jara_conform(
        "run",
        "--target-file",
        str(arm.out_file),
        "--rules",
        RULE,
        "--quick",
        "--yes",
        "--seed",
        "1",
        "--timeout-scale",
        str(TIMEOUT_SCALE),
        "--report-dir",
        str(folder),
        "--package",
    )
    assert done.returncode == 1, done.stdout[-3000:] + done.stderr[-3000:]
    return done, folder


def _failure_cards(page: str) -> list[str]:
    return re.findall(r'<section class="failure[^"]*">.*?</section>', page, re.S)


def test_the_failing_card_plots_a_state_bit_that_never_changed(failing_run):
    _, folder = failing_run
    report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    rule = next(r for r in report["rules"] if r["id"] == RULE)
    assert rule["verdict"] == "fail", rule
    page = (folder / "report.html").read_text(encoding="utf-8")
    cards = [card for card in _failure_cards(page) if RULE in card]
    assert cards, "no failure card of the rule"
    for card in cards:
        assert "<svg" in card, "the failing card has no plot"
        caption = re.search(r"<figcaption[^>]*>(.*?)</figcaption>", card, re.S)
        assert caption and "state bits" in caption.group(1), card[:2000]
        assert "servo_on 0x01" in card  # the state-bit panel, labelled


def _measure(browser: str, page: Path, width: int, profile: Path) -> list[dict]:
    done = subprocess.run(
        [browser, *CHROMIUM_FLAGS, f"--window-size={width},{WINDOW_HEIGHT}",
         f"--user-data-dir={profile}", "--dump-dom", page.resolve().as_uri()],
        capture_output=True,
        text=True,
        timeout=BROWSER_TIMEOUT_S,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r'<pre id="measured">(.*?)</pre>', done.stdout, re.S)
    assert found, "the measuring script did not run"
    return json.loads(html.unescape(found.group(1)))


@pytest.mark.parametrize("width", WINDOW_WIDTHS)
def test_header_values_never_break_inside_a_word(failing_run, tmp_path, width):
    browser = _chromium()
    _, folder = failing_run
    page = tmp_path / "report.html"
    text = (folder / "report.html").read_text(encoding="utf-8")
    page.write_text(
        text.replace("</body>", f"<script>{MEASURE_JS}</script></body>"),
        encoding="utf-8",
    )
    values = _measure(browser, page, width, tmp_path / "profile")
    assert len(values) >= 8, values
    broken = {v["id"] or v["text"]: v["broken"] for v in values if v["broken"]}
    assert not broken, f"words broken across lines at {width} px: {broken}"
    spread = {
        v["id"] or v["text"]: v["lines"]
        for v in values
        if v["id"] != "fact-target" and v["lines"] != v["breaks"] + 1
    }
    assert not spread, f"header values on more than one line at {width} px: {spread}"


# -- the package, re-tarred --------------------------------------------------------


def _unpack(package: Path, into: Path) -> Path:
    with tarfile.open(package, "r:gz") as tar:
        if hasattr(tarfile, "data_filter"):  # Python 3.10.12 and later
            tar.extractall(into, filter="data")
        else:
            tar.extractall(into)  # noqa: S202 - our own package, in tmp_path
    return into / ROOT


def _retar(folder: Path, out: Path) -> Path:
    """As a person re-tars an unpacked package: the folder and its files,
    with a directory entry for the folder."""
    with tarfile.open(out, "w:gz") as tar:
        tar.add(folder, arcname=ROOT)
    with tarfile.open(out, "r:gz") as tar:
        assert any(m.isdir() for m in tar.getmembers())
    return out


def _verify(package: Path) -> tuple[int, list[str]]:
    done = jara_conform("verify-package", str(package))
    assert "Traceback" not in done.stdout + done.stderr, done.stderr
    return done.returncode, done.stdout.splitlines()


def test_a_package_re_tarred_with_directory_entries_still_verifies(
    failing_run, tmp_path
):
    _, folder = failing_run
    unpacked = _unpack(folder / PACKAGE, tmp_path / "unpacked")
    code, lines = _verify(_retar(unpacked, tmp_path / "again.tar.gz"))
    assert code == 0, lines
    assert "intact" in lines[0], lines
    assert not any(ROOT in line for line in lines), lines


def test_verify_package_names_exactly_the_file_changed_or_added(failing_run, tmp_path):
    _, folder = failing_run
    unpacked = _unpack(folder / PACKAGE, tmp_path / "unpacked")
    page = unpacked / "report.html"
    page.write_text(page.read_text(encoding="utf-8") + "<!-- edited -->")
    code, lines = _verify(_retar(unpacked, tmp_path / "changed.tar.gz"))
    assert code == 1, lines
    assert "ALTERED (1 file differs: 1 altered)" in lines[0], lines
    findings = [line for line in lines[1:] if line.startswith("  - ")]
    assert len(findings) == 1 and findings[0].startswith("  - report.html was altered")

    page.write_text(page.read_text(encoding="utf-8").removesuffix("<!-- edited -->"))
    (unpacked / "notes.txt").write_text("added after the run\n")
    code, lines = _verify(_retar(unpacked, tmp_path / "added.tar.gz"))
    assert code == 1, lines
    assert "ALTERED (1 file differs: 1 added)" in lines[0], lines
    findings = [line for line in lines[1:] if line.startswith("  - ")]
    assert findings == ["  - notes.txt was added (the manifest does not list it)"]


# Other faults whose failing card must show the rule's own evidence: the
# ideal line of a relative linear motion run as PTP, the gripper axis of a
# gripper that moves the wrong way (labelled the gripper, not an axis number).
CARD_EVIDENCE = (
    ("linear_as_ptp", "MID.LIN.3", ("ideal line", "measured path")),
    ("gripper_inverted", "MID.GRIP.1", ("gripper axis", "closeGripper (0 %)")),
)


@pytest.mark.parametrize(("fault", "rule", "shown"), CARD_EVIDENCE)
def test_a_failing_card_plots_the_evidence_of_its_rule(
    serve, tmp_path, fault, rule, shown
):
    arm = serve("--fault", fault)
    done = jara_conform(
        "run", "--target-file", str(arm.out_file), "--rules", rule, "--quick",
        "--yes", "--seed", "1", "--timeout-scale", str(TIMEOUT_SCALE),
        "--report-dir", str(tmp_path),
    )  # fmt: skip
    assert done.returncode == 1, done.stdout[-3000:] + done.stderr[-3000:]
    page = (tmp_path / "report.html").read_text(encoding="utf-8")
    cards = [card for card in _failure_cards(page) if f">{rule}<" in card]
    assert cards, f"no failure card of {rule}"
    for card in cards:
        figure = re.search(r"<svg.*?</svg>", card, re.S)
        assert figure, f"the card of {rule} has no plot"
        for text in shown:
            assert text in figure.group(0), f"{text!r} not in the plot of {rule}"
        assert "axis 7" not in figure.group(0)
