"""config/*.yaml and the node pages in msg_docs/ are generated from the declared parameter specs;
a parameter whose default, range or description changed without regenerating them fails here."""
from __future__ import annotations

from pathlib import Path

from auv_planner_ros.ros import gen_docs

REPO = Path(__file__).resolve().parents[1]


def test_parameter_files_and_pages_match_the_declared_parameters(capsys) -> None:
    assert gen_docs.main(['--root', str(REPO), '--check']) == 0, capsys.readouterr().err


def test_every_node_has_a_parameter_file_and_a_page() -> None:
    files = gen_docs.render_all(REPO)
    names = {p.name for p in files}
    assert 'hybrid_planner.yaml' in names and 'astar_planner.yaml' in names
    assert {'hybrid_planner.md', 'baseline_planners.md', 'map_publisher.md', 'demo.md'} <= names
    for page in ('recorder.md', 'replay.md', 'bags.md'):
        assert (REPO / 'msg_docs' / page).is_file()
