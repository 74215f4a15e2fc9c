"""Finding the bag and checking that it can be read: a folder or an .mcap file, finished or not.

An unfinished bag (what a killed recorder leaves) is inspected through a repaired temporary
copy (salvaged_copy) when asked to.
"""

from __future__ import annotations

from pathlib import Path
import shutil

from ...bag.writer import MCAP_MAGIC
from .errors import InspectError

__all__ = ['OTHER_STORAGE', 'locate_bag', 'salvaged_copy']


# Bag files rosbags reads that are not plain MCAP: SQLite, and files compressed whole
# (`ros2 bag record --compression-mode file`).
OTHER_STORAGE = ('.db3', '.db3.zstd', '.mcap.zstd')


def _mcap_state(file: Path) -> str:
    """Return 'ok', 'empty', 'not-mcap', 'unreadable' or 'unfinished' for one .mcap file.

    Finished means the file ends with the footer magic and a summary that reads (perhaps
    without statistics: a writer may leave them out), which is what a recorder that was
    killed never writes.
    """
    from mcap.reader import make_reader

    try:
        with file.open('rb') as stream:
            head = stream.read(len(MCAP_MAGIC))
            if not head:
                return 'empty'
            if head != MCAP_MAGIC:
                return 'not-mcap'
            stream.seek(0, 2)
            if stream.tell() < 2 * len(MCAP_MAGIC):
                return 'unfinished'
            stream.seek(-len(MCAP_MAGIC), 2)
            if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return 'unfinished'
            stream.seek(0)
            try:
                make_reader(stream).get_summary()  # None: a finished file without summary
            except Exception:  # mcap raises several types for a damaged summary
                return 'unfinished'
    except OSError:
        return 'unreadable'
    return 'ok'


def locate_bag(path: str | Path) -> tuple[Path, str]:
    """Return (bag folder, state) for a bag folder or its .mcap file.

    state is 'ok' or 'unfinished' (an MCAP file without summary or a bag without
    metadata.yaml: what a killed recorder leaves). Raises InspectError for a missing path,
    an empty folder, an empty or non-MCAP file.
    """
    path = Path(path)
    if not path.exists():
        raise InspectError(f'{path}: no such bag')
    if path.is_file() and path.suffix != '.mcap' and (path.parent / 'metadata.yaml').exists() \
            and path.name.endswith(OTHER_STORAGE):
        return path.parent, _folder_state(path.parent)  # a file of an SQLite or compressed bag
    if path.is_file():
        state = _mcap_state(path)
        if state == 'empty':
            raise InspectError(f'{path}: the file is empty (0 bytes), not a bag')
        if state in ('not-mcap', 'unreadable'):
            raise InspectError(f'{path}: not a bag: not an MCAP file '
                               '(it does not start with the MCAP magic)')
        bag = path.parent
        if not (bag / 'metadata.yaml').exists():
            return bag, 'unfinished'
        return bag, _folder_state(bag)
    if not path.is_dir():
        raise InspectError(f'{path}: not a bag folder or an MCAP file')
    if not any(path.iterdir()):
        raise InspectError(f'{path}: the folder is empty, not a bag')
    return path, _folder_state(path)


def _folder_state(bag: Path) -> str:
    files = sorted(p for p in bag.glob('*.mcap') if p.is_file())
    has_meta = (bag / 'metadata.yaml').exists()
    if not files:
        if has_meta and any(p.name.endswith(OTHER_STORAGE) for p in bag.iterdir()):
            return 'ok'  # an SQLite bag, or a file-compressed one: rosbags reads them
        others = ', '.join(sorted(p.name for p in bag.iterdir())[:5])
        raise InspectError(f'{bag}: not a bag: no .mcap file in the folder (it has: {others})')
    for file in files:
        state = _mcap_state(file)
        if state == 'empty':
            raise InspectError(f'{file}: the file is empty (0 bytes); the recorder wrote '
                               'nothing, there is nothing to inspect')
        if state in ('not-mcap', 'unreadable'):
            raise InspectError(f'{file}: not an MCAP file (it does not start with the MCAP '
                               'magic); is this a bag?')
        if state == 'unfinished':
            return 'unfinished'
    return 'ok' if has_meta else 'unfinished'


def salvaged_copy(bag: Path, workdir: Path) -> tuple[Path, str]:
    """Repair a copy of the bag in workdir; return it and a warning for the output."""
    from ...bag import BagError, repair_bag

    copy = workdir / bag.name
    copy.mkdir()
    for item in bag.iterdir():
        if item.is_file() and (item.suffix in ('.mcap', '.yaml')):
            shutil.copy2(item, copy / item.name)
    try:
        report = repair_bag(copy)
    except BagError as exc:
        raise InspectError(f'{bag}: cannot salvage the bag: {exc}') from None
    lost = sum(f.messages_lost for f in report.files)
    return copy, (f'the bag is unfinished or damaged: inspected a repaired temporary copy '
                  f'({report.message_count} messages recovered, '
                  + (f'{lost} lost in corrupt chunks, ' if lost else '')
                  + f'{report.bytes_discarded} bytes discarded); '
                  f'run `unicycle-tracking bag repair {bag}` to fix it')
