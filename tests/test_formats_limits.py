"""Readers under hostile input (issue 12): NPZ members checked before they are
decompressed, lying headers, implausible recordings, time units."""

from __future__ import annotations

import io
import struct
import tracemalloc
import zipfile

import numpy as np
import pytest

from app.data.formats import RecordingError, read_bytes
from app.data.formats import npz as npz_mod
from app.data.formats import reader as reader_mod


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def _zip(members: dict[str, bytes], compression: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


T = np.linspace(0.0, 0.18, 10)
Q = np.column_stack([np.sin(T), np.cos(T)])
GOOD = {"t.npy": _npy(T), "q.npy": _npy(Q)}


def _header_only(shape: tuple[int, ...], dtype: str = "<f8") -> bytes:
    """A .npy header declaring ``shape`` with no data after it (a lying header)."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return b"\x93NUMPY\x01\x00"[:0] + buf.getvalue()


def test_a_valid_archive_still_reads() -> None:
    rec = read_bytes("ok.npz", _zip(GOOD))
    np.testing.assert_array_equal(rec.q, Q)


def test_a_compressed_archive_that_unpacks_beyond_the_limit_is_refused_before_unpacking() -> None:
    n_rows = npz_mod.MAX_NPZ_BYTES // (8 * 2) + 1000  # just over the limit, of zeros: compresses ~1000:1
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("t.npy", _npy(np.arange(n_rows, dtype=float)[:10]))
        with zf.open("q.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                      "shape": (n_rows, 2)})
            zero = bytes(1 << 20)
            left = n_rows * 16
            while left:
                fh.write(zero[: min(left, len(zero))])
                left -= min(left, len(zero))
    data = buf.getvalue()
    assert len(data) < npz_mod.MAX_NPZ_BYTES / 200
    tracemalloc.start()
    with pytest.raises(RecordingError, match=r"bomb.npz: the archive unpacks to 128.*MB limit"):
        read_bytes("bomb.npz", data)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6  # nothing was decompressed


def test_a_member_declaring_a_huge_shape_is_refused_by_its_header() -> None:
    data = _zip({"t.npy": _npy(T), "q.npy": _header_only((10**12, 7))})
    with pytest.raises(RecordingError, match=r"member 'q.npy': declares shape \(1000000000000, 7\)"):
        read_bytes("huge.npz", data)


def test_a_header_that_lies_about_the_data_is_a_clear_error() -> None:
    lie = _header_only((1000, 2)) + bytes(16 * 10)  # says 1000 rows, holds 10
    with pytest.raises(RecordingError, match=r"member 'q.npy': the .npy header declares shape \(1000, 2\).*lies"):
        read_bytes("lie.npz", _zip({"t.npy": _npy(T), "q.npy": lie}))
    garbage = b"\x93NUMPY\x01\x00" + struct.pack("<H", 20) + b"{'descr': <f8 broken"
    with pytest.raises(RecordingError, match=r"member 'q.npy': not a valid .npy header"):
        read_bytes("garbage.npz", _zip({"t.npy": _npy(T), "q.npy": garbage}))
    with pytest.raises(RecordingError, match=r"member 'q.npy': not a valid .npy header"):
        read_bytes("text.npz", _zip({"t.npy": _npy(T), "q.npy": b"just text"}))


@pytest.mark.parametrize("name", ["q.txt", "notes", "dir/"])
def test_a_member_that_is_not_npy_is_a_clear_error(name: str) -> None:
    with pytest.raises(RecordingError, match=r"is not a .npy array"):
        read_bytes("odd.npz", _zip({**GOOD, name: b"hello"}))


def test_object_arrays_are_refused_without_unpickling() -> None:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|O", "fortran_order": False, "shape": (2,)})
    member = buf.getvalue() + b"\x80\x04N."  # a pickle would follow
    with pytest.raises(RecordingError, match=r"dtype object is not a plain array type"):
        read_bytes("pickle.npz", _zip({"t.npy": _npy(T), "q.npy": member}))


def test_an_archive_of_many_members_is_refused_before_parsing_them() -> None:
    data = _zip({f"m{i}.npy": b"" for i in range(npz_mod.MAX_NPZ_MEMBERS + 1)}, zipfile.ZIP_STORED)
    with pytest.raises(RecordingError, match=r"65 members, more than the 64"):
        read_bytes("many.npz", data)


def test_a_damaged_member_is_a_clear_error() -> None:
    data = bytearray(_zip(GOOD, zipfile.ZIP_STORED))
    at = data.find(b"\x93NUMPY", data.find(b"q.npy")) + 200  # inside q's data
    data[at] ^= 0xFF
    with pytest.raises(RecordingError, match=r"member 'q.npy' cannot be read .*damaged"):
        read_bytes("crc.npz", bytes(data))


def test_fortran_ordered_members_keep_their_values() -> None:
    qf = np.asfortranarray(Q)
    rec = read_bytes("f.npz", _zip({"t.npy": _npy(T), "q.npy": _npy(qf)}))
    np.testing.assert_array_equal(rec.q, Q)


# --------------------------------------------------------------------------- plausibility


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (b"t,a\n0,1e308\n0.002,1\n0.004,1\n", "line 2, joint 'a': 1e+308 rad is more than four turns"),
        (b"t,a\n0,1\n2,1\n4,1\n", "sample rate of 0.5 Hz, outside the plausible 1 Hz–100 kHz (time stamps in ms"),
        (b"t,a\n0,1\n5e-298,1\n1e-297,1\n", "sample rate of 2e+297 Hz"),
        (b"t,a\n0,1\n1e300,1\n2e300,1\n", "span 2e+300 s, more than a day"),
        (b"t,a\n1e-300,1\n2e-300,1\n3e-300,1\n", "sample rate of 1e+300 Hz"),
    ],
    ids=["1e308-rad", "ms-as-s", "5e-298", "1e300-s", "1e-300-s"],
)
def test_implausible_recordings_are_refused_with_a_reason(text: bytes, fragment: str) -> None:
    with pytest.raises(RecordingError) as info:
        read_bytes("rec.csv", text)
    assert str(info.value).startswith("rec.csv") and fragment in str(info.value), str(info.value)


def test_time_units_convert_millisecond_stamps() -> None:
    text = b"t,a\n0,0.1\n2,0.2\n4,0.3\n6,0.4\n"
    rec = read_bytes("ms.csv", text, time_unit="ms")
    assert rec.sample_rate == pytest.approx(500.0)
    assert rec.t[-1] == pytest.approx(0.006)
    assert any("converted from ms to s" in n for n in rec.notes)
    assert read_bytes("ns.csv", b"t,a\n0,1\n2000000,2\n4000000,3\n", time_unit="ns").sample_rate == \
        pytest.approx(500.0)
    with pytest.raises(RecordingError, match="unknown time unit 'weeks'"):
        read_bytes("x.csv", text, time_unit="weeks")


def test_rates_and_sizes_that_set_work_are_bounded() -> None:
    with pytest.raises(RecordingError, match="1e\\+09 Hz is outside the plausible"):
        read_bytes("r.txt", b"0 1\n1 2\n", rate=1e9)
    # 2 samples a day apart resampled at 1 kHz: 86 million values
    with pytest.raises(RecordingError, match="more than 16,000,000 values"):
        read_bytes("r.txt", b"0 1\n0.5 1\n86400 2\n", rate=1000.0)
    wide = "0 " + " ".join(["0.1"] * 65) + "\n0.002 " + " ".join(["0.1"] * 65) + "\n"
    with pytest.raises(RecordingError, match="65 joint columns, more than the 64"):
        read_bytes("wide.txt", wide.encode())
    assert reader_mod.MAX_ABS_ANGLE == pytest.approx(8 * np.pi)


def _newer_version(data: bytes) -> bytes:
    """The archive with every central-directory entry's "version needed to extract" set to 6.4."""
    out = bytearray(data)
    at = out.find(b"PK\x01\x02")
    while at >= 0:
        out[at + 6:at + 8] = struct.pack("<H", 64)
        at = out.find(b"PK\x01\x02", at + 4)
    return bytes(out)


def test_an_archive_needing_a_newer_zip_version_is_a_clear_error() -> None:
    """Found by the fuzz run: zipfile raises NotImplementedError ("zip file version 6.4")."""
    with pytest.raises(RecordingError, match=r"rec\.npz: not a readable \.npz archive \(zip file version 6\.4\)"):
        read_bytes("rec.npz", _newer_version(_zip(GOOD)))


def _csv(seed: int) -> bytes:
    t = np.arange(50) * 0.002
    q = np.column_stack([np.sin(t + seed), np.cos(t)])
    return ("t,j1,j2\n" + "\n".join(f"{a!r},{b!r},{c!r}" for a, b, c in zip(t.tolist(), q[:, 0].tolist(), q[:, 1].tolist()))).encode()


def test_a_damaged_member_of_an_upload_archive_is_refused_on_its_own() -> None:
    """A zip of recordings with one member's data damaged (CRC mismatch): that member is named and
    refused, the others are read; an archive needing a newer zip version is refused as a whole."""
    from app.data.formats.archive import read_archive_bytes

    good = _zip({"a.csv": _csv(0), "b.csv": _csv(1), "c.csv": _csv(2)}, compression=zipfile.ZIP_STORED)
    damaged = bytearray(good)
    at = damaged.find(b"b.csv") + len("b.csv") + 20      # inside b.csv's stored data
    damaged[at] ^= 0x55
    items = read_archive_bytes("s.zip", bytes(damaged), read_bytes, lambda path, label: None)
    labels = [label for label, _ in items]
    assert labels == ["s.zip/a.csv", "s.zip/b.csv", "s.zip/c.csv"]
    assert not isinstance(items[0][1], str) and not isinstance(items[2][1], str)
    assert isinstance(items[1][1], str) and "s.zip/b.csv" in items[1][1] and "damaged" in items[1][1]
    with pytest.raises(RecordingError, match=r"s\.zip: not a readable zip archive \(zip file version 6\.4\)"):
        read_archive_bytes("s.zip", _newer_version(good), read_bytes, lambda path, label: None)
