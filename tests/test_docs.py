"""The docs: the README as the front page, the env pages generated from the docstrings, the link checker.

The site itself is built by ``make docs`` (warnings as errors) and looked at by ``make docs-screenshots``,
both in CI; these tests hold the pieces they rely on.
"""

from __future__ import annotations

import importlib.util
import re
import sys

import pytest
from conftest import ROOT

DOCS = ROOT / "docs"


def load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def generator():
    return load(DOCS / "_ext" / "segway_docs.py", "segway_docs")


@pytest.fixture(scope="module")
def checker():
    return load(DOCS / "check_links.py", "check_links")


def test_the_readme_is_a_front_page_that_opens_with_the_two_commands():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines; results and notes belong in docs/"
    block = lines[lines.index("```bash") + 1:lines.index("```")]
    assert [line.split()[:2] for line in block[:2]] == [["make", "demo"], ["make", "test"]]
    ci = (ROOT / ".ci" / "run").read_text()
    assert re.search(r"^make test$", ci, re.M), "CI runs the README's test command"


def test_every_link_of_the_readme_into_the_repository_exists():
    text = (ROOT / "README.md").read_text()
    targets = [link for link in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text) if "://" not in link]
    assert targets, "the README links into the docs"
    missing = [link for link in targets if not (ROOT / link).exists()]
    assert not missing, missing


def test_each_registered_id_gets_a_page_of_its_own_manual(generator):
    import segway_gym

    for env_id in segway_gym.ALL_ENV_IDS:
        page = generator.env_page(env_id)
        assert page.startswith(f"# {env_id}\n")
        for section in ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                        "Episode End", "Arguments", "Version History"):
            assert f"\n### {section}\n" in page, (env_id, section)  # the manual's sections, one level down
        registration = segway_gym.envs.registration
        for key in {**registration.ENV_DEFAULTS, **registration.TWO_WHEEL_DEFAULTS}[env_id]:
            assert f"| `{key}` |" in page
    assert "(5,)" in generator.env_page("SegwayRobust-v0")  # its own spaces, not Segway-v0's
    assert "(14,)" in generator.env_page("SegwayPath-v0") and "TwoWheelEnv" in generator.env_page("SegwayTurn-v0")


def test_a_manual_becomes_myst(generator):
    doc = """## Description

    A :class:`~segway_gym.SegwayEnv` and :func:`segway_gym.sim.physics.integrate`.

    >>> 1 + 1
    2
    """
    assert generator.is_manual(doc) and not generator.is_manual("A function.")
    myst = generator.to_myst(doc)
    assert "{py:class}`~segway_gym.SegwayEnv`" in myst and "{py:func}`segway_gym.sim.physics.integrate`" in myst
    assert "```pycon\n>>> 1 + 1\n2\n```" in myst


def test_the_link_checker_finds_broken_files_and_fragments(checker, tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "index.html").write_text(
        '<a href="sub/a.html#here">ok</a> <a href="sub/a.html#nowhere">bad fragment</a> <a href="b.html">gone</a>'
        ' <a href="https://example.invalid/x">external</a> <img src="sub/missing.png"> <a href="#top">self</a>'
        ' <p id="top"></p>')
    (tmp_path / "sub" / "a.html").write_text('<h1 id="here">A</h1><a href="../index.html">back</a>')
    broken = checker.broken_links(tmp_path)
    assert sorted(link for _, link in broken) == ["b.html", "sub/a.html#nowhere", "sub/missing.png"]
    (tmp_path / "index.html").write_text('<a href="sub/a.html#here">ok</a>')
    assert checker.broken_links(tmp_path) == []
