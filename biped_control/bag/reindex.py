"""
`biped_bag reindex`: make a bag whole again after its recorder died (SIGKILL, a full disk).

A killed recorder leaves its MCAP file without summary or footer (seeking readers such as
rosbags refuse it) and no `metadata.yaml`. :func:`reindex` scans the file's complete chunks
(:func:`biped_control.bag.mcap_file.scan`), cuts off only an incomplete tail, appends the
summary in place (the chunks stay where they are, byte for byte) and writes `metadata.yaml`
from the same index. A space reserve the recorder left (`.space_reserve`, see
:mod:`biped_control.bag.writer`) is deleted first, which also gives the summary room on a
full disk. A bag that was closed properly is reindexed to the same contents. Pure: no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from biped_control.bag import metadata
from biped_control.bag.mcap_file import McapError, finish_file, scan

#: The space reserve a recorder keeps in its bag directory while it writes.
RESERVE_FILE = '.space_reserve'


@dataclass(frozen=True)
class Reindexed:
    """What reindexing found: messages and chunks kept, bytes of incomplete tail cut."""

    path: Path
    messages: int
    chunks: int
    cut_bytes: int


def bag_file(directory: Path) -> Path:
    """Return the one `.mcap` file of a bag directory; McapError if none or several."""
    directory = Path(directory)
    if not directory.is_dir():
        raise McapError(f'{directory}: not a bag directory')
    files = sorted(directory.glob('*.mcap'))
    if len(files) != 1:
        raise McapError(f'{directory}: expected one .mcap file, found {len(files)}')
    return files[0]


def reindex(directory: Path) -> Reindexed:
    """Finish the bag's MCAP file in place and rewrite its `metadata.yaml`."""
    path = bag_file(directory)
    (Path(directory) / RESERVE_FILE).unlink(missing_ok=True)
    size = path.stat().st_size
    index = scan(path)
    information = metadata.bag_metadata(index, path.name)
    finish_file(path, index, {'serialized_metadata': metadata.dump(information)})
    metadata.write_metadata(Path(directory), information)
    return Reindexed(path, index.message_count, len(index.chunk_indexes),
                     max(0, size - index.data_end))
