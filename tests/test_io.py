"""Tests of lqgfourier.io: atomic writes, the streamed .npy writer, data-set round trips."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.io import (
    atomic_save_npy,
    atomic_write_json,
    atomic_write_text,
    file_sha256,
    load_dataset,
    load_npy,
    read_json,
    save_dataset,
    sidecar_path,
    stream_npy,
)


def _leftovers(folder: Path) -> list[str]:
    """Temporary files the atomic writers would leave behind on failure."""
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture
def screens() -> lf.Screens:
    rng = np.random.default_rng(3)
    phase = rng.normal(size=(7, 12, 12)).astype(np.float32)
    pupil = lf.circular_mask(12, 8.0, grid_diameter_m=8.0)
    return lf.Screens(phase, dt=5e-4, diameter=8.0, pupil=pupil)


@pytest.fixture
def modes() -> lf.Modes:
    rng = np.random.default_rng(4)
    return lf.Modes(rng.normal(size=(50, 2)), dt=1e-3, names=("tip", "tilt"), unit="arcsec")


# -- atomic helpers ----------------------------------------------------------------------


def test_atomic_save_npy_round_trip_and_replaces(tmp_path: Path) -> None:
    path = tmp_path / "a.npy"
    atomic_save_npy(path, np.zeros(3))
    atomic_save_npy(path, np.arange(4.0))
    np.testing.assert_array_equal(load_npy(path), np.arange(4.0))
    assert _leftovers(tmp_path) == []


def test_atomic_save_keeps_the_old_file_when_the_write_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "a.npy"
    atomic_save_npy(path, np.arange(3.0))

    def broken_save(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(np, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        atomic_save_npy(path, np.ones(5))
    monkeypatch.undo()
    np.testing.assert_array_equal(load_npy(path), np.arange(3.0))
    assert _leftovers(tmp_path) == []


def test_atomic_writes_get_the_umask_mode_not_0600(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "t.txt", "x")
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_atomic_write_json_and_read_json(tmp_path: Path) -> None:
    path = atomic_write_json(tmp_path / "m.json", {"a": np.float32(1.5), "b": np.arange(2)})
    assert read_json(path) == {"a": 1.5, "b": [0, 1]}
    with pytest.raises(ValueError, match=r"cannot write .* as JSON"):
        atomic_write_json(tmp_path / "nan.json", {"a": float("nan")})
    assert not (tmp_path / "nan.json").exists()


def test_read_json_corrupt_and_missing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": ')
    with pytest.raises(ValueError, match="corrupt"):
        read_json(bad)
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_json(tmp_path / "missing.json")


def test_writers_refuse_a_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist; create it"):
        atomic_save_npy(tmp_path / "nope" / "a.npy", np.zeros(2))
    with pytest.raises(ValueError, match="does not exist; create it"):
        stream_npy(tmp_path / "nope" / "a.npy", (2,))


def test_atomic_save_npy_refuses_objects(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="object array"):
        atomic_save_npy(tmp_path / "o.npy", np.array([None, 1], dtype=object))


# -- streamed writer ----------------------------------------------------------------------


def test_stream_npy_commits_only_at_the_end(tmp_path: Path) -> None:
    path = tmp_path / "frames.npy"
    with stream_npy(path, (5, 3, 3), dtype=np.float32) as out:
        assert isinstance(out, np.memmap)
        for t in range(5):
            out[t] = t
            # Nothing at the destination until the block ends: readers never see a partial file.
            assert not path.exists()
    back = load_npy(path, shape=(5, 3, 3), dtype=np.float32)
    assert isinstance(back, np.memmap)
    np.testing.assert_array_equal(back[:, 1, 2], np.arange(5.0))
    assert _leftovers(tmp_path) == []


def test_stream_npy_exception_leaves_old_file_and_no_temp(tmp_path: Path) -> None:
    path = tmp_path / "frames.npy"
    atomic_save_npy(path, np.full(2, 7.0))
    with pytest.raises(RuntimeError, match="interrupted"), stream_npy(path, (4,)) as out:
        out[:2] = 1.0
        raise RuntimeError("interrupted")
    np.testing.assert_array_equal(load_npy(path), [7.0, 7.0])
    assert _leftovers(tmp_path) == []


def test_stream_npy_explicit_commit_and_abort(tmp_path: Path) -> None:
    writer = stream_npy(tmp_path / "a.npy", (3,), dtype=np.int16)
    writer.array[:] = [1, 2, 3]
    assert writer.commit() == tmp_path / "a.npy"
    np.testing.assert_array_equal(load_npy(tmp_path / "a.npy", dtype=np.int16), [1, 2, 3])
    with pytest.raises(ValueError, match="closed"):
        writer.array  # noqa: B018
    other = stream_npy(tmp_path / "b.npy", (3,))
    other.abort()
    assert not (tmp_path / "b.npy").exists()
    assert _leftovers(tmp_path) == []


def test_stream_npy_bad_shape(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="non-negative"):
        stream_npy(tmp_path / "a.npy", (-1, 2))
    with pytest.raises(ValueError, match="tuple of integers"):
        stream_npy(tmp_path / "a.npy", 5)  # type: ignore[arg-type]


# -- load_npy on corrupt files ------------------------------------------------------------


def test_load_npy_detects_truncation_trailing_bytes_and_garbage(tmp_path: Path) -> None:
    path = atomic_save_npy(tmp_path / "a.npy", np.ones((10, 4, 4), np.float32))
    raw = path.read_bytes()
    cut = tmp_path / "cut.npy"
    cut.write_bytes(raw[:-8])
    with pytest.raises(ValueError, match="truncated"):
        load_npy(cut)
    long = tmp_path / "long.npy"
    long.write_bytes(raw + b"\0" * 4)
    with pytest.raises(ValueError, match="longer than its header"):
        load_npy(long)
    garbage = tmp_path / "garbage.npy"
    garbage.write_bytes(b"not an npy file at all")
    with pytest.raises(ValueError, match=r"not a valid \.npy"):
        load_npy(garbage)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_npy(tmp_path / "missing.npy")


def test_load_npy_checks_expected_shape_and_dtype(tmp_path: Path) -> None:
    path = atomic_save_npy(tmp_path / "a.npy", np.ones((2, 3), np.float32))
    with pytest.raises(ValueError, match=r"has shape \(2, 3\), expected \(3, 2\)"):
        load_npy(path, shape=(3, 2))
    with pytest.raises(ValueError, match="has dtype float32, expected float64"):
        load_npy(path, dtype=np.float64)


def test_file_sha256_matches_hashlib(tmp_path: Path) -> None:
    import hashlib

    path = tmp_path / "x.bin"
    path.write_bytes(b"lqgfourier")
    assert file_sha256(path) == hashlib.sha256(b"lqgfourier").hexdigest()


# -- data sets ----------------------------------------------------------------------------


def test_screens_round_trip_memmapped(tmp_path: Path, screens: lf.Screens) -> None:
    path = save_dataset(screens, tmp_path / "run.npy", provenance={"seed": 5})
    back = load_dataset(path, verify=True)
    assert isinstance(back, lf.Screens)
    # Screens keeps an ndarray view of the read-only map: nothing is copied into RAM.
    assert not back.phase.flags.owndata and not back.phase.flags.writeable
    # Loaded into RAM, the frames are the data set's own: read-only too, and not copied.
    in_ram = load_dataset(path, mmap=False).phase
    assert not in_ram.flags.writeable and in_ram.base is not None and in_ram.base.flags.owndata
    np.testing.assert_array_equal(back.phase, screens.phase)
    assert back.phase.dtype == np.float32
    assert (back.dt, back.diameter) == (screens.dt, screens.diameter)
    np.testing.assert_array_equal(back.pupil, screens.pupil)
    meta = read_json(sidecar_path(path))
    assert meta["provenance"] == {"seed": 5}
    assert meta["kind"] == "screens" and meta["shape"] == [7, 12, 12]


def test_full_pupil_is_stored_as_null(tmp_path: Path) -> None:
    s = lf.Screens(np.zeros((2, 4, 4)), dt=1e-3, diameter=1.0)
    path = save_dataset(s, tmp_path / "full")
    assert read_json(sidecar_path(path))["pupil"] is None
    assert load_dataset(path).pupil.all()


def test_modes_round_trip(tmp_path: Path, modes: lf.Modes) -> None:
    path = save_dataset(modes, tmp_path / "sub" / "tt")  # folder created, .npy appended
    assert path == tmp_path / "sub" / "tt.npy"
    back = load_dataset(tmp_path / "sub" / "tt.json", mmap=False)  # sidecar path accepted
    assert isinstance(back, lf.Modes)
    np.testing.assert_array_equal(back.values, modes.values)
    assert back.names == ("tip", "tilt") and back.unit == "arcsec" and back.dt == 1e-3


def test_missing_sidecar_is_explained(tmp_path: Path) -> None:
    atomic_save_npy(tmp_path / "bare.npy", np.zeros((3, 2)))
    with pytest.raises(FileNotFoundError, match=r"no sidecar bare\.json.*load_modes"):
        load_dataset(tmp_path / "bare.npy")
    with pytest.raises(FileNotFoundError, match="no such data file"):
        load_dataset(tmp_path / "absent.npy")


def test_mismatched_frames_and_sidecar(tmp_path: Path, screens: lf.Screens) -> None:
    path = save_dataset(screens, tmp_path / "run")
    atomic_save_npy(path, np.zeros((3, 12, 12), np.float32))  # frames replaced behind its back
    with pytest.raises(ValueError, match="do not match their sidecar"):
        load_dataset(path)


def test_checksum_catches_same_shape_corruption(tmp_path: Path, screens: lf.Screens) -> None:
    path = save_dataset(screens, tmp_path / "run")
    atomic_save_npy(path, np.zeros((7, 12, 12), np.float32))
    load_dataset(path)  # same shape and dtype: only the checksum can tell
    with pytest.raises(ValueError, match="does not match the checksum"):
        load_dataset(path, verify=True)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m.update(format="other"), "not an lqgfourier data-set sidecar"),
        (lambda m: m.update(format_version=99), "upgrade lqgfourier"),
        (lambda m: m.update(kind="cube"), "unknown kind 'cube'"),
        (lambda m: m.pop("dt"), "has no 'dt'"),
        (lambda m: m.update(dt="fast"), "'dt' has the wrong type"),
        (lambda m: m.update(pupil=["01"]), "'pupil' must be 12 strings"),
        (lambda m: m.update(dt=-1.0), "dt must be > 0"),
    ],
)
def test_corrupt_sidecar(tmp_path: Path, screens: lf.Screens, edit, message: str) -> None:
    path = save_dataset(screens, tmp_path / "run")
    meta = json.loads(sidecar_path(path).read_text())
    edit(meta)
    sidecar_path(path).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message):
        load_dataset(path)


def test_sidecar_not_json(tmp_path: Path, screens: lf.Screens) -> None:
    path = save_dataset(screens, tmp_path / "run")
    sidecar_path(path).write_text("{{{")
    with pytest.raises(ValueError, match="corrupt"):
        load_dataset(path)


def test_save_rejects_bad_input(tmp_path: Path, screens: lf.Screens) -> None:
    with pytest.raises(ValueError, match="Screens or Modes"):
        save_dataset(np.zeros((3, 4, 4)), tmp_path / "x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="provenance must be JSON-serialisable"):
        save_dataset(screens, tmp_path / "x", provenance={"f": object()})
    assert list(tmp_path.iterdir()) == []  # nothing written before the check


def test_interrupted_save_leaves_no_stale_pairing(
    tmp_path: Path, screens: lf.Screens, modes: lf.Modes, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_dataset(modes, tmp_path / "run")
    import lqgfourier.io.dataset as io_module

    def fail(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    # Dies once the new frames are complete, just before they would replace the old ones.
    monkeypatch.setattr(io_module, "file_sha256", fail)
    with pytest.raises(KeyboardInterrupt):
        save_dataset(screens, path)
    monkeypatch.undo()
    # Nothing was replaced: the old (modes) pair is whole and passes its checksum.
    back = load_dataset(path, verify=True)
    assert isinstance(back, lf.Modes)
    np.testing.assert_array_equal(back.values, modes.values)
    assert _leftovers(tmp_path) == []

    # Dies after the frames are replaced, before the new sidecar is written: the old
    # sidecar is gone already, so the pair cannot be misread as the old data set.
    def fail_json(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(io_module, "atomic_write_json", fail_json)
    with pytest.raises(KeyboardInterrupt):
        save_dataset(screens, path)
    monkeypatch.undo()
    with pytest.raises(FileNotFoundError, match="no sidecar"):
        load_dataset(path)
    assert _leftovers(tmp_path) == []


def test_stream_then_write_sidecar_equals_save_dataset(
    tmp_path: Path, screens: lf.Screens
) -> None:
    from lqgfourier.io import write_sidecar

    path = tmp_path / "streamed.npy"
    with stream_npy(path, screens.phase.shape, dtype=screens.phase.dtype) as out:
        for t in range(screens.n_frames):
            out[t] = screens.phase[t]
    streamed = lf.Screens(load_npy(path), dt=5e-4, diameter=8.0, pupil=screens.pupil)
    assert write_sidecar(streamed, path, provenance={"seed": 5}) == tmp_path / "streamed.json"
    saved = save_dataset(screens, tmp_path / "saved", provenance={"seed": 5})
    a, b = read_json(sidecar_path(path)), read_json(sidecar_path(saved))
    assert a == b  # same fields, same checksum: the two routes are interchangeable
    np.testing.assert_array_equal(load_dataset(path, verify=True).phase, screens.phase)


def test_write_sidecar_refuses_frames_of_another_shape(
    tmp_path: Path, screens: lf.Screens
) -> None:
    from lqgfourier.io import write_sidecar

    path = atomic_save_npy(tmp_path / "other.npy", np.zeros((3, 12, 12), np.float32))
    with pytest.raises(ValueError, match=r"has shape \(3, 12, 12\), expected \(7, 12, 12\)"):
        write_sidecar(screens, path)
    assert not sidecar_path(path).exists()
