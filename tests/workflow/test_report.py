"""report.html of a run folder: every link resolves, and the page renders in headless Chromium
(skipped with a message where no Chromium or Chrome is installed)."""

from __future__ import annotations

import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from fem_grains.workflow.report import PICTURES, write_report
from tests.workflow.test_run import tiny  # noqa: F401  (the fixture: one tiny run through the CLI)

SUMMARY = {
    "title": "a <test> run",
    "n_grains": 3,
    "steps": 120,
    "wall_s": 1.5,
    "quasi_static": True,
    "max_kinetic_to_internal": 0.004,
    "energies": {"kinetic": 1e-9, "internal": 2e-7},
    "chains": {"n_pair_contacts": 3, "n_strong_contacts": 1, "overlap_percent": 50.0,
               "definition": "force chains: ...", "force_chain_grains": [1, 2]},
    "per_grain": {"label": [1, 2, 3]},
}


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if (tag, k) in (("a", "href"), ("img", "src"), ("link", "href"), ("script", "src")):
                self.links.append(v)


def _folder(d: Path) -> Path:
    """A run folder with small PNGs (a blue band of matplotlib's C0 on white), summary and scene."""
    import matplotlib.image

    img = np.ones((150, 240, 3))
    img[40:110, 30:210] = np.array([0x1F, 0x77, 0xB4]) / 255
    for name in list(PICTURES) + ["stress_strain.png", "energy.png"]:
        matplotlib.image.imsave(d / name, img)
    (d / "summary.json").write_text("{}")
    (d / "scene.toml").write_text('type = "grains"\ntitle = "a <test> run"\n')
    return d


def test_report_links_resolve_and_hold_the_summary(tmp_path):
    d = _folder(tmp_path)
    page = write_report(d, SUMMARY)
    text = page.read_text()
    parser = _Links()
    parser.feed(text)
    assert parser.links, "the page links nothing"
    for link in parser.links:
        assert not re.match(r"^[a-z]+:|^/", link), f"not a relative link: {link}"
        assert (d / link).is_file(), f"broken link {link}"
    for name in list(PICTURES) + ["stress_strain.png", "energy.png", "summary.json", "scene.toml"]:
        assert f'"{name}"' in text, name
    # the summary table: nested blocks flattened, long lists left out, text escaped
    assert "chains.overlap_percent" in text and "energies.internal" in text and "per_grain" not in text
    assert "a &lt;test&gt; run" in text and "<test>" not in text
    # a missing picture is not linked
    (d / "grains3d.png").unlink()
    assert '"grains3d.png"' not in write_report(d, SUMMARY).read_text()


def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome", "headless_shell"):
        path = shutil.which(name)
        if path:
            return path
    return None


def test_report_renders_in_headless_chromium(tmp_path):
    browser = _browser()
    if browser is None:
        pytest.skip("no chromium/chrome binary on PATH: install one (e.g. apt-get install chromium) to render "
                    "report.html in this test")
    d = _folder(tmp_path)
    page = write_report(d, SUMMARY)
    shot = tmp_path / "shot.png"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=1280,2400",
           f"--screenshot={shot}", page.resolve().as_uri()]
    subprocess.run(cmd, capture_output=True, timeout=120, check=False, env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert shot.is_file(), "chromium wrote no screenshot"
    import matplotlib.image

    img = matplotlib.image.imread(shot)
    assert img.shape[0] >= 2000 and img.shape[1] >= 1200
    # not a blank page: the images and the text make the picture vary
    grey = img[..., :3].mean(axis=2)
    assert grey.std() > 0.05
    # the pictures were loaded: pixels of their blue band (matplotlib's C0, #1f77b4)
    rgb = img[..., :3]
    blue = np.all(np.abs(rgb - np.array([0x1F, 0x77, 0xB4]) / 255) < 0.08, axis=2)
    assert blue.sum() > 5 * 70 * 180 * 0.9  # five pictures at their natural size


def test_grain_pair_forces_of_a_pressed_block_match_the_force_vector():
    """The nodal contacts of the solver's BodyContact, mapped to grain pairs (serial; the 2-rank
    version is tests/mpi/test_pictures_mpi.py)."""
    from mpi4py import MPI

    from tests.mpi.test_pictures_mpi import contact_pair_check

    contact_pair_check(MPI.COMM_SELF)


def test_a_run_folder_has_the_pictures_and_a_report_whose_links_resolve(tiny):
    """The tiny oedometer of tests/workflow/test_run.py through the command line."""
    _, out, summary = tiny
    for name in ("sections.png", "chains.png", "grains3d.png", "report.html", "sections.npz"):
        assert (out / name).is_file(), name
        assert name == "sections.npz" or name in summary["files"], name
    ch = summary["chains"]
    assert ch["n_force_chain_grains"] == ch["n_stress_chain_grains"] == len(ch["force_chain_grains"])
    assert summary["timings_s"]["pictures"] > 0
    # the sections of every field time (0, 0.5, 1)
    with np.load(out / "sections.npz") as d:
        assert len(d["times"]) == 3
    parser = _Links()
    parser.feed((out / "report.html").read_text())
    assert "sections.png" in parser.links and "scene.toml" in parser.links
    for link in parser.links:
        assert (out / link).is_file(), f"broken link {link}"
