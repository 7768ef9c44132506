"""Every relative link in the README and docs/ points at a file of the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_relative_links_resolve(page):
    targets = [t for t in LINK.findall(page.read_text()) if "://" not in t and not t.startswith("mailto:")]
    missing = [t for t in targets if not (page.parent / t).exists()]
    assert not missing, f"{page.name} links to missing files: {missing}"


def test_the_policy_page_example_runs(tmp_path, monkeypatch):
    """docs/dvla_policy.md's example, with a 64-decision budget (16-step rollouts) instead of 20k."""
    from sb3_dvla import DenoisingPathDistribution

    page = (ROOT / "docs" / "dvla_policy.md").read_text()
    code = page.split("```python\n", 1)[1].split("```", 1)[0]
    assert "model.learn(20_000)" in code and "verbose=1)" in code
    code = code.replace("model.learn(20_000)", "model.learn(64)").replace("verbose=1)", "n_steps=16, batch_size=64)")
    monkeypatch.chdir(tmp_path)  # the example saves reach_dvla.zip
    namespace: dict = {}
    exec(code, namespace)
    assert namespace["chunks"].shape == (4, 8, 4)
    assert isinstance(namespace["dist"], DenoisingPathDistribution) and (tmp_path / "reach_dvla.zip").exists()
