"""Cell formatting shared by the benchmark report's sections (numbers, Markdown tables)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

from .variants import display_name

__all__ = ['f_len', 'f_smooth', 'f_rate', 'f_time', 'f_num', 'pair', 'md_table', 'name',
           'replace_marked', 'update_marked']


def f_len(v: float) -> str:
    return f'{v:.2f}' if math.isfinite(v) else '—'


def f_smooth(v: float) -> str:
    if not math.isfinite(v):
        return '—'
    return f'{v:.3g}' if (v == 0 or abs(v) < 1e-3 or abs(v) >= 1e3) else f'{v:.4f}'


def f_rate(v: float) -> str:
    return f'{v:.3f}' if math.isfinite(v) else '—'


def f_time(v: float) -> str:
    if not math.isfinite(v):
        return '—'
    if v >= 100:
        return f'{v:.0f}'
    if v >= 0.01:
        return f'{v:.3f}'
    return f'{v:.2g}'


def f_num(v: float, digits: int = 3) -> str:
    return f'{v:.{digits}f}' if math.isfinite(v) else '—'


def pair(ours: str, paper: str, flagged: bool = False) -> str:
    return f'{ours} / {paper}{" ⚠" if flagged else ""}'


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]],
             align: Sequence[str] | None = None) -> list[str]:
    align = align or (['l'] + ['r'] * (len(header) - 1))
    sep = ['---:' if a == 'r' else ':---' for a in align]
    out = ['| ' + ' | '.join(header) + ' |', '| ' + ' | '.join(sep) + ' |']
    out += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return out + ['']


def name(p: str) -> str:
    return display_name(p)


def replace_marked(text: str, block: str, lines: Sequence[str]) -> str:
    """``text`` with the lines between ``<!-- begin BLOCK -->`` and ``<!-- end BLOCK -->``
    replaced (the markers stay): how a command keeps its figures in the README current."""
    begin, end = f'<!-- begin {block} -->', f'<!-- end {block} -->'
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f'no "{begin}" ... "{end}" block to regenerate')
    body = '\n'.join(lines).strip('\n')
    return text[:i + len(begin)] + '\n' + body + '\n' + text[j:]


def update_marked(path: Path | str, blocks: Mapping[str, Sequence[str]]) -> None:
    """Regenerate the named blocks of a Markdown file in place (every block must exist)."""
    p = Path(path)
    text = p.read_text()
    for block, lines in blocks.items():
        text = replace_marked(text, block, lines)
    p.write_text(text)
