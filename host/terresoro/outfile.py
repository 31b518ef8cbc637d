"""Writing the project's output files safely: checked before the work, never over an input,
never half written.

- check_output(path, option) before a long computation: the folder must exist and the path must
  not be a folder, so no result is computed and then lost;
- refuse_inputs(outputs, inputs): an output that is (or resolves to) one of the same command's
  inputs is refused, so a typo cannot overwrite a world, a plan or a primitives CSV;
- atomic_write / atomic_path: the file is written under a temporary name in the same folder and
  renamed over the target, so an interrupted write leaves the old file or the new one, never half.

This module sits below the ground floors (like docfile.py): every layer may use it.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


class OutputError(ValueError):
    """An output path that cannot or must not be written; the message names the option and path."""


def _label(option: str | None, path: Path) -> str:
    return f"{option} {path}" if option else str(path)


def check_output(path: str | Path, option: str | None = None) -> Path:
    """The output path, after checking that it can be created: its folder exists, it is no folder."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{_label(option, path)}: is a folder, expected a file name")
    parent = path.parent
    if not parent.is_dir():
        raise OutputError(f"{_label(option, path)}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) and not (path.exists() and os.access(path, os.W_OK)):
        raise OutputError(f"{_label(option, path)}: folder {parent} is not writable")
    return path


def check_output_dir(path: str | Path, option: str | None = None, create: bool = True) -> Path:
    """An output folder: created (with parents) when missing; refused when it is a file."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{_label(option, path)}: is a file, expected a folder")
    if create:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{_label(option, path)}: cannot create the folder ({exc.strerror})") from None
    return path


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def refuse_inputs(outputs: dict, inputs: dict) -> None:
    """OutputError when an output resolves to an input, or two outputs to the same file.

    outputs: {option: path}, inputs: {what: path or list of paths}; None entries are skipped."""
    ins = []
    for what, value in inputs.items():
        for p in (value if isinstance(value, (list, tuple)) else [value]):
            if p is not None:
                ins.append((what, Path(p)))
    outs = [(opt, Path(p)) for opt, p in outputs.items() if p is not None]
    for opt, out in outs:
        for what, src in ins:
            if _same(out, src):
                raise OutputError(f"{opt} {out}: is an input of this command ({what} {src});"
                                  f" refusing to overwrite it (choose another output name)")
    for i, (opt, out) in enumerate(outs):
        for opt2, out2 in outs[i + 1:]:
            if _same(out, out2):
                raise OutputError(f"{opt} and {opt2} are the same file {out}: give them different names")


@contextmanager
def atomic_path(path: str | Path):
    """Yields a temporary path beside `path` (same suffix, so writers that look at it pick the same
    format); on success it is renamed over `path`, on failure removed."""
    path = Path(path)
    if path.exists() and not path.is_file():
        # a device or a pipe (/dev/stdout, /dev/full): nothing to rename over; write in place
        yield path
        return
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent or ".")
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        if path.exists():
            os.chmod(tmp, path.stat().st_mode & 0o777)
        else:
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, data: str | bytes) -> None:
    """Write text or bytes to `path` atomically; an OSError names `path`, not the temporary file."""
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            if isinstance(data, str):
                tmp.write_text(data)
            else:
                tmp.write_bytes(data)
    except OSError as exc:
        if exc.filename == str(path):
            raise
        raise OSError(exc.errno, exc.strerror, str(path)) from None
