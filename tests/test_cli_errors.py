"""Bad input at the command line: one line on stderr and exit status 2, never a traceback."""

from __future__ import annotations

import io
import json
import struct
import time
import zipfile
import zlib

import numpy as np
import pytest

from tograsp.cli import main
from tograsp.core.errors import FileFormatError, InputError
from tograsp.io.scene import load_scene, save_scene


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture()
def scene_file(tmp_path, observation):
    path = tmp_path / "scene.npz"
    save_scene(path, observation)
    return path


def _npz(path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(f"{name}.npy", data)


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _members_of(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name[:-4]: archive.read(name) for name in archive.namelist()}


def test_a_missing_config_file_is_one_line(tmp_path, capsys):
    assert main(["demo", "--config", str(tmp_path / "nonexistent.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "ConfigError" in _one_line_error(capsys)


def test_replay_from_a_folder_without_a_run_is_one_line(tmp_path, capsys):
    assert main(["replay", "--from", str(tmp_path)]) == 2
    assert "decisions.jsonl" in _one_line_error(capsys)


def test_an_output_path_that_is_a_file_is_refused_before_any_work(tmp_path, scene_file, capsys):
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    assert main(["select", str(scene_file), "pick up the box", "--out", str(taken)]) == 2
    assert "which is a file" in _one_line_error(capsys)
    assert main(["demo", "--out", str(taken)]) == 2
    assert "which is a file" in _one_line_error(capsys)


def test_bad_part_ids_are_a_typed_error(tmp_path, capsys):
    assert main(["memory", "--db", str(tmp_path / "m.db"), "add", "--from", str(tmp_path), "--part", "1,a",
                 "--reason", "x"]) == 2
    assert "--part" in _one_line_error(capsys)


@pytest.mark.parametrize("argv", [["demo", "--seed", "-1"], ["memory", "serve", "--from", ".", "--port", "70000"],
                                  ["bench", "protocol", "--trials", "0"]])
def test_out_of_range_numbers_are_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2
    assert "expected" in capsys.readouterr().err


def test_an_undecodable_byte_in_the_instruction_is_handled(tmp_path, scene_file, capsys):
    out = tmp_path / "run"
    code = main(["select", str(scene_file), "pick up the box \udcff", "--out", str(out)])
    assert code in (0, 1)
    from tograsp.core.decision_record import read_jsonl

    (record,) = list(read_jsonl(out / "decisions.jsonl"))
    assert record.instruction.endswith("\ufffd")


def test_a_huge_declared_image_is_refused_before_it_is_materialised(tmp_path, scene_file):
    members = _members_of(scene_file)
    # a 16000 x 12000 x 3 image would take 576 MB; its header is read, and refused, before any data
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "|u1", "fortran_order": False,
                                                  "shape": (12000, 16000, 3)})
    members["rgb"] = buffer.getvalue() + bytes(1024)  # the header claims far more than is there
    hostile = tmp_path / "huge.npz"
    _npz(hostile, members)
    with pytest.raises(FileFormatError, match="max_pixels"):
        load_scene(hostile)


@pytest.mark.parametrize("member,array,match", [
    ("depth_m", np.zeros((4, 4), np.complex64), "real float"),
    ("K", np.array(["a"] * 9).reshape(3, 3), "real float"),
])
def test_non_numeric_members_are_refused(tmp_path, scene_file, member, array, match):
    members = _members_of(scene_file)
    members[member] = _npy(array)
    hostile = tmp_path / "bad.npz"
    _npz(hostile, members)
    with pytest.raises(FileFormatError, match=match):
        load_scene(hostile)


def test_deeply_nested_metadata_is_a_clean_error(tmp_path, scene_file):
    members = _members_of(scene_file)
    nested = "[" * 100000 + "]" * 100000
    members["meta_json"] = _npy(np.frombuffer(nested.encode(), dtype=np.uint8))
    hostile = tmp_path / "nested.npz"
    _npz(hostile, members)
    with pytest.raises(FileFormatError, match="meta_json"):
        load_scene(hostile)


def test_a_corrupt_member_is_a_clean_error(tmp_path, scene_file):
    members = _members_of(scene_file)
    members["depth_m"] = members["depth_m"][:200]  # truncated data
    hostile = tmp_path / "cut.npz"
    _npz(hostile, members)
    with pytest.raises(FileFormatError):
        load_scene(hostile)


def test_a_complex_depth_or_a_skewed_camera_is_refused(observation):
    from dataclasses import replace

    with pytest.raises(InputError, match="real-valued"):
        replace(observation, depth_m=observation.depth_m.astype(np.complex64))
    K = observation.K.copy()
    K[0, 1] = 1e4
    with pytest.raises(InputError, match="skew"):
        replace(observation, K=K)


def test_the_metadata_of_a_good_scene_still_reads(scene_file):
    scene = load_scene(scene_file)
    assert scene.observation.rgb.dtype == np.uint8
    assert json.dumps(scene.metadata) == "{}"


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


def _set_in_headers(raw: bytes, local_at: int, central_at: int, value: bytes) -> bytes:
    """Overwrite a field of every local and central zip header (the flags, the compression method)."""
    data = bytearray(raw)
    for signature, at in ((b"PK\x03\x04", local_at), (b"PK\x01\x02", central_at)):
        start = data.find(signature)
        while start != -1:
            data[start + at:start + at + len(value)] = value
            start = data.find(signature, start + 4)
    return bytes(data)


def _raw_zip(members: dict[str, tuple[bytes, int, int]]) -> bytes:
    """A zip of raw deflate streams: name -> (stream, uncompressed size, CRC-32)."""
    out, central = io.BytesIO(), []
    for name, (stream, size, crc) in members.items():
        offset, encoded = out.tell(), name.encode()
        out.write(struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, 8, 0, 0x21, crc, len(stream), size,
                              len(encoded), 0) + encoded + stream)
        central.append(struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, 8, 0, 0x21, crc, len(stream),
                                   size, len(encoded), 0, 0, 0, 0, 0, offset) + encoded)
    start = out.tell()
    out.write(b"".join(central))
    out.write(struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, len(central), len(central), out.tell() - start,
                          start, 0))
    return out.getvalue()


def _deflate(data: bytes) -> bytes:
    compressor = zlib.compressobj(6, zlib.DEFLATED, -15)
    return compressor.compress(data) + compressor.flush()


@pytest.mark.parametrize("how, match", [("encrypted", "encrypted"), ("method_99", "compression method"),
                                        ("corrupt", "decompressing")])
def test_an_encrypted_unsupported_or_corrupt_archive_is_a_clean_error(tmp_path, scene_file, how, match):
    raw = scene_file.read_bytes()
    if how == "encrypted":
        hostile = _set_in_headers(raw, 6, 8, b"\x01\x00")
    elif how == "method_99":
        hostile = _set_in_headers(raw, 8, 10, struct.pack("<H", 99))
    else:
        members = {f"{n}.npy": (_deflate(d), len(d), zlib.crc32(d)) for n, d in _members_of(scene_file).items()}
        stream, size, crc = members["depth_m.npy"]
        members["depth_m.npy"] = (stream[:8] + bytes(b ^ 0x5A for b in stream[8:]), size, crc)
        hostile = _raw_zip(members)
    path = tmp_path / f"{how}.npz"
    path.write_bytes(hostile)
    with pytest.raises(FileFormatError, match=match):
        load_scene(path)


@pytest.mark.parametrize("member, match", [("K", "small matrix"), ("depth_m", "bytes decompressed")])
def test_a_zip_bomb_is_refused_from_its_header(tmp_path, scene_file, member, match):
    # 2 GiB of float64 zeros (within the element limit) from a few kB of deflate: after a full flush
    # the stream refers to nothing before it, so one compressed MiB repeated inflates MiB after MiB
    blocks = 2047
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (blocks * (1 << 20) // 8,)})
    compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
    head = compressor.compress(header.getvalue()) + compressor.flush(zlib.Z_FULL_FLUSH)
    zeros = compressor.compress(bytes(1 << 20)) + compressor.flush(zlib.Z_FULL_FLUSH)
    members = {f"{n}.npy": (_deflate(d), len(d), zlib.crc32(d)) for n, d in _members_of(scene_file).items()}
    members[f"{member}.npy"] = (head + zeros * blocks + compressor.flush(), header.tell() + blocks * (1 << 20), 0)
    path = tmp_path / "bomb.npz"
    path.write_bytes(_raw_zip(members))
    assert path.stat().st_size < 4 << 20
    started = time.perf_counter()
    with pytest.raises(FileFormatError, match=match):
        load_scene(path)
    assert time.perf_counter() - started < 2  # refused before inflating anything


@pytest.mark.parametrize("surrogate", ["\udfff", "\ud800", "\ud800\udc00"])
def test_lone_surrogates_outside_the_escape_range_are_replaced(tmp_path, scene_file, surrogate):
    from tograsp.cli import _clean_text

    assert main(["select", str(scene_file), f"pick up the box {surrogate}", "--out", str(tmp_path / "run")]) in (0, 1)
    assert _clean_text(f"a{surrogate}b") == "a" + "\ufffd" * len(surrogate) + "b"
    assert _clean_text("caf\udcc3\udca9") == "caf\u00e9"


@pytest.mark.parametrize("setting", ["antipodal.seed = -1", "antipodal.closing_angles_deg = []",
                                     "antipodal.insertion_depths_m = [nan, nan, nan]",
                                     "antipodal.num_seeds = -9223372036854775808", "parts.slices = 1000000000"])
def test_an_out_of_range_proposer_or_parts_setting_is_one_line(tmp_path, scene_file, capsys, setting):
    # fuzz cases config:3226622224 (a ValueError from numpy), config:2639312409 (7.5 GiB), an IndexError and a hang
    config = tmp_path / "c.toml"
    config.write_text(setting + "\n", encoding="utf-8")
    started = time.perf_counter()
    assert main(["select", str(scene_file), "Pick up the box.", "--config", str(config),
                 "--out", str(tmp_path / "o")]) == 2
    line = _one_line_error(capsys)
    section, key = setting.split(" = ")[0].split(".")
    assert "ConfigError" in line and f"{'AntipodalConfig' if section == 'antipodal' else 'PartsConfig'}.{key}: " \
        "expected" in line, line
    assert time.perf_counter() - started < 10
