"""What an FMU's shared library exports and needs, read from its ELF dynamic section (no
readelf needed); shared by the FMI 2.0 and FMI 3.0 validators."""

from __future__ import annotations

import struct

from .errors import BuildFailure

ALLOWED_LIBRARIES = {"libc.so.6", "libm.so.6"}  # what an FMU of ours may need at load time


class ElfError(BuildFailure, ValueError):
    """An FMU's shared library that is not the ELF file it should be (a validation failure)."""


def elf_dynamic_info(data: bytes) -> tuple[list[str], list[str]]:
    """(exported symbol names, DT_NEEDED libraries) of a 64-bit little-endian ELF shared object."""
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ElfError("not a 64-bit little-endian ELF file")
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + k * shentsize) for k in range(shnum)]

    def strings(index: int, offset: int) -> str:
        base = sections[index][4] + offset
        return data[base : data.index(b"\0", base)].decode()

    exported, needed = [], []
    for _name, kind, _flags, _addr, offset, size, link, _info, _align, entsize in sections:
        if kind == 11:  # SHT_DYNSYM
            for k in range(size // entsize):
                st_name, st_info, st_other, st_shndx, _value, _size = struct.unpack_from(
                    "<IBBHQQ", data, offset + k * entsize
                )
                bind, visibility = st_info >> 4, st_other & 3
                if st_shndx != 0 and bind in (1, 2) and visibility == 0 and st_name:  # defined, global/weak, default
                    exported.append(strings(link, st_name))
        elif kind == 6:  # SHT_DYNAMIC
            for k in range(size // 16):
                tag, value = struct.unpack_from("<qQ", data, offset + 16 * k)
                if tag == 1:  # DT_NEEDED
                    needed.append(strings(link, value))
                elif tag == 0:
                    break
    return exported, needed
