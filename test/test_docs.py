"""The README and docs/: the newcomer's two commands, the doc map, and links that resolve.

ROS-free: reads Markdown files only. A relative link resolves when its file exists and, with
a `#fragment`, when the target has a heading of that anchor (GitHub's rule: lower case,
punctuation dropped, spaces to hyphens, `-1`, `-2` for repeats).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
PAGES = sorted([README, ROOT / 'bench' / 'README.md', ROOT / 'config' / 'README.md',
                *(ROOT / 'docs').glob('*.md')])

# docs/inspect_json.md (the `inspect --json` spec) is written in another branch of issue 22;
# until it is merged, a link to it may dangle. Only this file is let off.
NOT_YET_MERGED = {ROOT / 'docs' / 'inspect_json.md'}

LINK = re.compile(r'!?\[(?:[^\]]|\][^(])*\]\(<?([^)\s>]+)>?(?:\s+"[^"]*")?\)')
FENCE = re.compile(r'^(```|~~~).*?^\1', re.MULTILINE | re.DOTALL)
HEADING = re.compile(r'^#{1,6}\s+(.+?)\s*#*\s*$', re.MULTILINE)
CODE_SPAN = re.compile(r'`[^`\n]*`')
# A repository path named in prose, such as `test/faults/test_stall_reason.py`.
MENTION = re.compile(
    r'(?<![\w/.$-])((?:docs|test|bench|config|tools)/[\w/.-]*\w\.(?:md|py|yaml|json|xml|png))')


def prose(text: str) -> str:
    """Drop the fenced code blocks."""
    return FENCE.sub('', text)


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for heading in HEADING.findall(prose(path.read_text(encoding='utf-8'))):
        text = re.sub(r'\[([^\]]*)\]\([^)]*\)', r'\1', heading)  # a link's text only
        slug = re.sub(r'[^\w\- ]', '', text.replace('`', '').strip().lower()).replace(' ', '-')
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f'{slug}-{n}')
    return out


def links(path: Path) -> list[str]:
    return LINK.findall(prose(path.read_text(encoding='utf-8')))


def test_every_relative_link_resolves() -> None:
    bad = []
    for page in PAGES:
        for target in links(page):
            if re.match(r'[a-z][a-z0-9+.-]*:', target):  # https:, mailto:
                continue
            file_part, _, fragment = target.partition('#')
            dest = (page.parent / file_part).resolve() if file_part else page
            if dest in NOT_YET_MERGED and not dest.exists():
                continue
            if not dest.exists():
                bad.append(f'{page.relative_to(ROOT)}: {target}: no such file')
            elif fragment and dest.suffix == '.md' and fragment not in anchors(dest):
                bad.append(f'{page.relative_to(ROOT)}: {target}: no such heading')
    assert not bad, '\n'.join(bad)


def test_every_repository_path_the_docs_name_exists() -> None:
    bad = []
    for page in PAGES:
        for path in MENTION.findall(prose(page.read_text(encoding='utf-8'))):
            dest = ROOT / path
            if not dest.exists() and dest not in NOT_YET_MERGED:
                bad.append(f'{page.relative_to(ROOT)}: {path}')
    assert not bad, '\n'.join(bad)


def test_the_readme_starts_with_the_two_commands_and_the_node_graph() -> None:
    text = README.read_text(encoding='utf-8')
    sections = re.findall(r'^## (.+)$', text, re.MULTILINE)
    assert sections[:2] == ['Two commands', 'The node graph'], sections
    first_block = re.search(r'^```sh\n(.*?)^```', text, re.MULTILINE | re.DOTALL)
    assert first_block is not None
    commands = [line.split('#')[0].strip() for line in first_block.group(1).splitlines()]
    assert commands == ['make run', 'make test'], commands
    assert first_block.start() < text.index('## The node graph')
    assert 'make run     # set up everything, then run the main job' in text
    assert 'make test    # set up everything, then run the whole test suite' in text
    assert 'records the run to an MCAP bag in `bags/`' in text
    assert '```mermaid' in text


def test_the_readme_is_short_and_has_the_real_robot_lines() -> None:
    text = README.read_text(encoding='utf-8')
    assert len(text.encode('utf-8')) <= 10_000, len(text.encode('utf-8'))
    assert '## On a real robot, in five lines' in text
    assert 'unicycle-tracking run config/real_base.yaml --plant none --network' in text


def test_the_doc_map_links_every_page() -> None:
    linked = {(README.parent / target.partition('#')[0]).resolve()
              for target in links(README)}
    pages = {page.resolve() for page in (ROOT / 'docs').glob('*.md')} | NOT_YET_MERGED
    pages |= {ROOT / 'bench' / 'README.md', ROOT / 'config' / 'README.md'}
    missing = sorted(str(page.relative_to(ROOT)) for page in pages - linked)
    assert not missing, missing


def test_time_md_is_merged_into_time_and_alignment() -> None:
    assert not (ROOT / 'docs' / 'time.md').exists()
    assert '### Which node needs a sim-time clock' in (
        ROOT / 'docs' / 'time_and_alignment.md').read_text(encoding='utf-8')


def test_the_failure_table_is_in_docs_failures() -> None:
    text = (ROOT / 'docs' / 'failures.md').read_text(encoding='utf-8')
    table = text[text.index('| fault | what the stack does |'):].split('\n\n')[0]
    rows = table.splitlines()[2:]
    assert len(rows) >= 43, len(rows)  # one row per fault, as moved out of the README
    assert 'test/faults/' in text
    assert '[docs/failures.md](docs/failures.md)' in README.read_text(encoding='utf-8')


@pytest.mark.parametrize('page', PAGES, ids=lambda page: str(page.relative_to(ROOT)))
def test_the_docs_describe_what_is_not_its_history(page: Path) -> None:
    # Issue numbers and "no longer", "any more", "used to" tell a past version's story. Code
    # spans are left out: they quote names and output, not prose.
    text = CODE_SPAN.sub('', prose(page.read_text(encoding='utf-8')))
    found = re.findall(r'\bissues? \d+|\bno longer\b|\bany ?more\b|\bused to\b', text, re.I)
    assert not found, found
