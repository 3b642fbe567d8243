"""Writing files safely: never half a file where a whole one was, never over a command's input.

Every file the project writes goes through :func:`atomic_path`: it is written under a
temporary name beside its place and renamed into place only once complete, so an interrupt,
a full disk or a crash leaves the old file (or none), never a truncated one. An output named
like an input of the same command is refused (:func:`refuse_overwriting`).
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path

from stewart_fmu.errors import StewartError


class OutputError(StewartError):
    """An output that may not be written there (an input of the same command, the file system's root)."""


def _new_temporary(path: Path) -> Path:
    """An empty file of a name no one else has, beside ``path``.

    Created with mode 0o666 less the umask, as ``open`` creates files: ``tempfile.mkstemp``'s
    0o600 would make every result private to its writer.
    """
    for _ in range(100):
        name = path.parent / f".{path.stem}.{secrets.token_hex(6)}.partial{path.suffix}"
        try:
            os.close(os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return name
    raise OutputError(f"{path}: could not create a temporary file beside it")  # 100 name clashes in a row


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path beside ``path`` (with its suffix) to write to; renamed onto ``path`` when the block ends.

    The file is flushed to disk before the rename. If the block raises (also on Ctrl-C), the
    temporary file is removed and ``path`` is left as it was. The file gets the permissions of
    the file it replaces, or a new file's (the user's umask), as a plain ``open`` would give.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _new_temporary(path)
    try:
        if path.exists():
            os.chmod(temporary, stat.S_IMODE(path.stat().st_mode))
        yield temporary
        with open(temporary, "rb+") as written:
            os.fsync(written.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_text_atomically(path: Path | str, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def write_bytes_atomically(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)


def _same(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def refuse_overwriting(output: Path, inputs: Iterable[Path], option: str = "--out") -> None:
    """Raise :class:`OutputError` when ``output`` is one of ``inputs`` (the same file by path or by inode)."""
    for given in inputs:
        if _same(Path(output), Path(given)):
            raise OutputError(f"{option} {output}: that is an input of this command ({given}); write to another file")


def output_folder(text: str) -> Path:
    """A ``--out`` folder as typed: ``~`` expanded, the file system's root refused."""
    path = Path(text).expanduser()
    if path.resolve() == Path(path.resolve().anchor):
        raise OutputError(f"--out {text}: the file system's root; give a folder of its own")
    return path
