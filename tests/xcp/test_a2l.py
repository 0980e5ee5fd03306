"""The generated hstv.a2l read back by pya2ldb (an ASAP2 reader that is not ours): every
measurement and characteristic with the address, type and size our reader and the master
use, inside the ``hstv_ecu`` symbol of the library it was written from (pyelftools)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from elftools.elf.elffile import ELFFile

from hstv_hil.cli import main
from hstv_hil.xcp import a2l

pytest.importorskip("pya2l")


def _symbol(library: Path, name: str) -> tuple[int, int]:
    with library.open("rb") as f:
        table = ELFFile(f).get_section_by_name(".symtab") or ELFFile(f).get_section_by_name(
            ".dynsym"
        )
        (symbol,) = table.get_symbol_by_name(name)
        return int(symbol["st_value"]), int(symbol["st_size"])


@pytest.mark.parametrize("vehicle", ["hstv-18t", "hstv-32t"])
def test_pya2ldb_reads_back_every_object_where_our_reader_does(
    vehicle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pya2l import import_a2l, model

    from hstv_hil.firmware.a2l import sil_library

    path = tmp_path / "hstv.a2l"
    assert main(["firmware", "a2l", str(path), "--vehicle", vehicle]) == 0
    ours = a2l.read(path)
    monkeypatch.chdir(tmp_path)  # pya2ldb writes its database beside the file
    session = import_a2l(os.fspath(path.name), progress_bar=False, loglevel="WARNING")
    theirs_m = {m.name: m for m in session.query(model.Measurement).all()}
    theirs_c = {c.name: c for c in session.query(model.Characteristic).all()}
    theirs_a = {a.name: a for a in session.query(model.AxisPts).all()}
    assert set(theirs_m) == set(ours.measurements)
    assert set(theirs_c) | set(theirs_a) == set(ours.characteristics)
    base, size = _symbol(sil_library(), "hstv_ecu")
    for name, v in ours.measurements.items():
        m = theirs_m[name]
        assert (m.ecu_address.address, m.datatype) == (v.address, v.datatype), name
        assert base <= v.address and v.address + v.size <= base + size, name
    for name, v in ours.characteristics.items():
        c = theirs_c.get(name) or theirs_a[name]
        assert c.address == v.address, name
        assert base <= v.address and v.address + v.size <= base + size, name
    maps = [c for c in theirs_c.values() if c.type == "MAP"]
    assert maps and all(len(c.axis_descr) == 2 for c in maps)
    assert ours.can_id_master == 0x7F0 and ours.can_id_slave == 0x7F1 and ours.event == "step_10ms"


def test_an_elf_without_the_image_or_of_another_layout_is_refused(tmp_path: Path) -> None:
    import subprocess

    src = tmp_path / "x.c"
    src.write_text("char hstv_ecu[16];\nint main(void) { return hstv_ecu[0]; }\n")
    subprocess.run(["cc", str(src), "-o", str(tmp_path / "x")], check=True)
    assert main(["firmware", "a2l", str(tmp_path / "a.a2l"), "--elf", str(tmp_path / "x")]) == 2
    assert main(["firmware", "a2l", str(tmp_path / "a.a2l"), "--elf", str(src)]) == 2
