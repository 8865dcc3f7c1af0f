"""Every relative link of the README, CONTRIBUTING.md, docs/ and msg_docs/ reaches an existing
file, and a link to a heading (``page.md#anchor``) reaches a heading of that page, with
GitHub's anchors: when a section moves between pages, a link left behind fails here."""
from __future__ import annotations

from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / 'README.md', ROOT / 'CONTRIBUTING.md', *(ROOT / 'docs').rglob('*.md'),
                *(ROOT / 'msg_docs').glob('*.md')])
LINK = re.compile(r'\]\(([^)\s]+)\)')


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = heading.replace('`', '').replace('\\', '').strip().lower()
    return re.sub(r'[^\w\- ]', '', text).replace(' ', '-')


def anchors(page: Path) -> set[str]:
    found, fence = set(), False
    for line in page.read_text().splitlines():
        if line.startswith('```'):
            fence = not fence
        elif not fence and line.startswith('#'):
            found.add(anchor(line.lstrip('#')))
    return found


def test_the_anchor_rule_matches_githubs():
    assert anchor(' Ocean currents: time- and energy-optimal planning') == \
        'ocean-currents-time--and-energy-optimal-planning'
    assert anchor(" The `auv-planner` command") == 'the-auv-planner-command'
    assert anchor(' The metaheuristics over seeds 0–9') == 'the-metaheuristics-over-seeds-09'


@pytest.mark.parametrize('page', PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_reach_a_file_and_a_heading(page: Path):
    broken = []
    for target in LINK.findall(page.read_text()):
        if re.match(r'[a-z]+:', target):   # http:, https:, mailto:
            continue
        path, _, name = target.partition('#')
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(f'{target}: no such file')
        elif name and dest.suffix == '.md' and name not in anchors(dest):
            broken.append(f'{target}: no heading with that anchor')
    assert not broken, broken
