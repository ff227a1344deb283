"""Zip archives from others (SSP packages, FMUs) read and unpacked within stated limits.

Every member is checked from the central directory before a byte is inflated: its name
(relative, no ``..``, no drive or backslash: nothing lands outside the target folder),
the member count, each member's and the total uncompressed size, and the compression
ratio of large members (a zip bomb inflates kilobytes into gigabytes). Members are then
inflated in chunks straight to disk, counting the bytes that really come out (zipfile
stops a member at its declared size and checks its CRC). A refusal is one
``ArchiveRefused`` (a CosimError: exit 2) naming the archive and the member, never the
temporary folder it was going to.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import BinaryIO

from cosim.errors import CosimError

CHUNK = 1 << 20


@dataclass(frozen=True)
class Limits:
    """What one archive may hold. ``ratio`` applies to members above ``ratio_from`` bytes
    (small text files compress well without being bombs)."""

    members: int = 10_000
    member_bytes: int = 1 << 30  # 1 GiB: one FMU binary or resource
    total_bytes: int = 2 << 30  # 2 GiB unpacked in all
    ratio: float = 200.0  # uncompressed / compressed
    ratio_from: int = 1 << 20
    xml_bytes: int = 64 << 20  # a description read into memory (SSD, SSV, modelDescription)


LIMITS = Limits()


class ArchiveRefused(CosimError):
    """A member or the archive beyond a limit, or a member name that leaves the folder."""


def _mb(n: float) -> str:
    return f"{n / (1 << 20):.3g} MiB"


def member_path(name: str) -> PurePosixPath:
    """The member's relative path, or ValueError saying why it would leave the target."""
    if "\\" in name or "\0" in name:
        raise ValueError("a backslash or NUL in its name")
    p = PurePosixPath(name)
    if p.is_absolute() or (p.parts and ":" in p.parts[0]):
        raise ValueError("an absolute path")
    if ".." in p.parts:
        raise ValueError("'..' in its path")
    return p


def check_members(archive: zipfile.ZipFile, where: str, limits: Limits = LIMITS) -> list[zipfile.ZipInfo]:
    """The archive's members, each checked against ``limits`` from the central directory
    (nothing inflated yet); ArchiveRefused naming ``where`` and the member otherwise."""
    infos = archive.infolist()
    if len(infos) > limits.members:
        raise ArchiveRefused(f"{where}: {len(infos)} members, more than the limit of {limits.members}")
    total = 0
    for info in infos:
        try:
            member_path(info.filename)
        except ValueError as e:
            raise ArchiveRefused(
                f"{where}: member {info.filename!r} is refused: {e} (members must stay inside the archive's folder)"
            ) from None
        if info.file_size > limits.member_bytes:
            raise ArchiveRefused(
                f"{where}: member {info.filename}: {_mb(info.file_size)} unpacked, more than "
                f"the limit of {_mb(limits.member_bytes)} for one member"
            )
        if info.file_size > limits.ratio_from and info.file_size > limits.ratio * max(info.compress_size, 1):
            ratio = info.file_size / max(info.compress_size, 1)
            raise ArchiveRefused(
                f"{where}: member {info.filename}: compressed {ratio:.0f} to 1 "
                f"({_mb(info.compress_size)} to {_mb(info.file_size)}), more than the limit of "
                f"{limits.ratio:g} to 1 (a zip bomb?)"
            )
        total += info.file_size
        if total > limits.total_bytes:
            raise ArchiveRefused(
                f"{where}: more than {_mb(limits.total_bytes)} unpacked in all (the limit), "
                f"reached at member {info.filename}"
            )
    return infos


def read_text_member(archive: zipfile.ZipFile, name: str, where: str, limits: Limits = LIMITS) -> bytes:
    """One member read into memory (a description file), refused above ``limits.xml_bytes``."""
    info = archive.getinfo(name)
    if info.file_size > limits.xml_bytes:
        raise ArchiveRefused(
            f"{where}: member {name}: {_mb(info.file_size)}, more than the limit of "
            f"{_mb(limits.xml_bytes)} for a description file"
        )
    return _inflate(archive, info, where, None, limits.xml_bytes)


def _inflate(archive: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, out: BinaryIO | None, cap: int) -> bytes:
    """Inflate one member in chunks, into ``out`` (a binary file) or returned as bytes;
    refused if more than ``cap`` bytes come out whatever the header said."""
    parts, n = [], 0
    try:
        with archive.open(info) as src:
            while chunk := src.read(CHUNK):
                n += len(chunk)
                if n > cap:
                    raise ArchiveRefused(f"{where}: member {info.filename}: inflates past {_mb(cap)} (the limit)")
                if out is None:
                    parts.append(chunk)
                    continue
                try:
                    out.write(chunk)
                except OSError as e:  # a full disk, a file-size limit
                    raise CosimError(
                        f"{where}: member {info.filename}: cannot write it unpacked ({e.strerror or e})"
                    ) from None
    except zipfile.BadZipFile as e:  # a bad CRC, a truncated member
        raise ArchiveRefused(f"{where}: member {info.filename} is damaged ({e})") from None
    except (RuntimeError, NotImplementedError, EOFError, OSError) as e:  # encrypted, unknown method
        raise ArchiveRefused(f"{where}: member {info.filename} cannot be read ({e})") from None
    return b"".join(parts)


def extract_member(archive: zipfile.ZipFile, name: str, target: Path, where: str, limits: Limits = LIMITS) -> Path:
    """One member inflated to the file ``target`` (streamed)."""
    info = archive.getinfo(name)
    with open(target, "wb") as out:
        _inflate(archive, info, where, out, min(limits.member_bytes, info.file_size))
    return target


def extract_all(path: str | Path, folder: str | Path, where: str, limits: Limits = LIMITS) -> None:
    """Every member of the archive ``path`` into ``folder``, checked (``check_members``)
    and streamed (the declared sizes checked there bound what inflates)."""
    folder = Path(folder)
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise ArchiveRefused(f"{where}: not a zip archive") from None
    except OSError as e:
        raise CosimError(f"{where}: cannot read it ({e.strerror or e})") from None
    with archive:
        infos = check_members(archive, where, limits)
        for info in infos:
            rel = member_path(info.filename)
            target = folder.joinpath(*rel.parts)
            try:
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                out = open(target, "wb")
            except OSError as e:  # a member that is a file and a folder at once; a full disk
                raise ArchiveRefused(
                    f"{where}: member {info.filename} cannot be unpacked "
                    f"({e.strerror or e}: a file and a folder of the same name?)"
                ) from None
            with out:
                _inflate(archive, info, where, out, info.file_size)


__all__ = [
    "Limits",
    "LIMITS",
    "ArchiveRefused",
    "check_members",
    "read_text_member",
    "extract_member",
    "extract_all",
    "member_path",
]
