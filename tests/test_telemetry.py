"""Tests of lqgfourier.telemetry: pseudo-open loop, the Keck loader, the generic loader."""

from __future__ import annotations

import hashlib
import re
import struct
from pathlib import Path

import numpy as np
import pytest

import lqgfourier as lf
from lqgfourier.telemetry import (
    KECK_DIR_ENV,
    STUDY_KECK_FORMULA,
    keck_directory,
    load_keck,
    load_modes,
    pseudo_open_loop,
    shipped_keck_directory,
)


@pytest.fixture
def keck_dir() -> Path:
    # The package ships night n0088; $LQGFOURIER_KECK_DIR may point at another copy.
    return keck_directory()


def _closed_loop(open_loop: np.ndarray, *, loop_gain: float, command_lag: int, scale: float):
    """Run an integrator loop on a known disturbance; return (residuals, stored commands).

    The correction applied at frame t is ``correction[t - command_lag]`` (command_lag >= 1:
    the correction of frame t uses residual t); the loop stores
    its commands as ``correction / scale`` (other sign and units when scale < 0).
    """
    n = open_loop.shape[0]
    correction = np.zeros_like(open_loop)
    residuals = np.zeros_like(open_loop)
    for t in range(n):
        applied = correction[t - command_lag] if t >= command_lag else 0.0
        residuals[t] = open_loop[t] - applied
        correction[t] = (correction[t - 1] if t else 0.0) + loop_gain * residuals[t]
    return residuals, correction / scale


# -- pseudo_open_loop ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("sign", "gain", "command_lag"),
    [(1, 1.0, 1), (1, 1.0, 2), (-1, 0.6, 1), (-1, 2.5, 3), (1, 0.3, 2)],
)
def test_recovers_the_disturbance_of_a_simulated_loop(
    sign: int, gain: float, command_lag: int
) -> None:
    rng = np.random.default_rng(0)
    truth = np.cumsum(rng.normal(size=(400, 2)), axis=0)
    # Commands stored as sign * correction / gain: the formula must undo exactly that.
    residuals, commands = _closed_loop(
        truth, loop_gain=0.4, command_lag=command_lag, scale=sign * gain
    )
    rebuilt = pseudo_open_loop(residuals, commands, sign=sign, gain=gain, command_lag=command_lag)
    assert rebuilt.shape == (400 - command_lag, 2)
    np.testing.assert_allclose(rebuilt, truth[command_lag:], rtol=0, atol=1e-9)


def test_formula_and_alignment_by_hand() -> None:
    r = np.array([[1.0], [2.0], [3.0], [4.0]])
    c = np.array([[10.0], [20.0], [30.0], [40.0]])
    # open_loop[i] = r[i + 1] - 0.5 * c[i]
    out = pseudo_open_loop(r, c, sign=-1, gain=0.5, command_lag=1)
    np.testing.assert_array_equal(out[:, 0], [2 - 5, 3 - 10, 4 - 15])
    np.testing.assert_array_equal(pseudo_open_loop(r, c, command_lag=0)[:, 0], [11, 22, 33, 44])


def test_modes_in_modes_out() -> None:
    r = lf.Modes(np.ones((10, 2)), dt=2e-3, names=("tip", "tilt"), unit="arcsec")
    c = lf.Modes(np.full((10, 2), 0.5), dt=2e-3)
    out = pseudo_open_loop(r, c, command_lag=2)
    assert isinstance(out, lf.Modes)
    assert (out.n_frames, out.dt, out.names, out.unit) == (8, 2e-3, ("tip", "tilt"), "arcsec")
    np.testing.assert_array_equal(out.values, 1.5)
    one_d = pseudo_open_loop(np.ones(5), np.ones(5))
    assert one_d.shape == (4,)


def test_study_formula_is_sign_minus_one_gain_0_6() -> None:
    # The foundation issue's statement of the reference study's Keck formula.
    assert STUDY_KECK_FORMULA == {"sign": -1, "gain": 0.6, "command_lag": 1}
    out = pseudo_open_loop(np.array([1.0, 1.0]), np.array([1.0, 1.0]), **STUDY_KECK_FORMULA)
    np.testing.assert_allclose(out, [0.4])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sign": 0}, "sign must be"),
        ({"sign": True}, "sign must be"),
        ({"gain": -0.6}, "gain must be > 0"),
        ({"command_lag": -1}, "command_lag must be >= 0"),
        ({"command_lag": 1.5}, "command_lag must be an integer"),
        ({"command_lag": 6}, "needs more than command_lag=6 frames"),
    ],
)
def test_bad_options(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        pseudo_open_loop(np.ones((6, 2)), np.ones((6, 2)), **kwargs)


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="same shape"):
        pseudo_open_loop(np.ones((6, 2)), np.ones((5, 2)))
    with pytest.raises(ValueError, match=r"1-D \(n_frames,\) or 2-D"):
        pseudo_open_loop(np.ones((6, 2, 2)), np.ones((6, 2, 2)))
    with pytest.raises(ValueError, match="NaN or infinite"):
        pseudo_open_loop(np.array([1.0, np.nan]), np.ones(2))
    with pytest.raises(ValueError, match="numeric"):
        pseudo_open_loop(np.array(["a", "b"]), np.ones(2))
    with pytest.raises(ValueError, match="different dt"):
        pseudo_open_loop(lf.Modes(np.ones((4, 1)), dt=1e-3), lf.Modes(np.ones((4, 1)), dt=2e-3))


# -- Keck ---------------------------------------------------------------------------------


def test_shipped_open_loop_is_centroid_plus_previous_command(keck_dir: Path) -> None:
    # The data's README: OpenLoop = Centroid[1:] + Commands[:-1], to 1.5e-8
    # arcsec (the float32 rounding of the stored sum).
    shipped = load_keck(keck_dir, signal="open_loop")
    residual = load_keck(keck_dir, signal="residual")
    commands = load_keck(keck_dir, signal="commands")
    rebuilt = pseudo_open_loop(residual, commands, sign=1, gain=1.0, command_lag=1)
    assert rebuilt.n_frames == shipped.n_frames == residual.n_frames - 1
    np.testing.assert_allclose(rebuilt.values, shipped.values, rtol=0, atol=1.5e-8)
    # The other sign is far off (the commands' RMS is ~0.08 arcsec): the test can fail.
    wrong = pseudo_open_loop(residual, commands, sign=-1)
    assert np.max(np.abs(wrong.values - shipped.values)) > 0.1


def test_keck_modes_layout(keck_dir: Path) -> None:
    ol = load_keck(keck_dir)
    # Shapes from the data's README: Centroid/Commands (35806, 2), OpenLoop (35805, 2).
    assert ol.values.shape == (35805, 2)
    assert (ol.names, ol.unit, ol.dt) == (("tip", "tilt"), "arcsec", 1e-3)
    residual = load_keck(keck_dir, signal="residual", dt=2e-3)
    assert residual.values.shape == (35806, 2) and residual.dt == 2e-3
    # Big-endian float32 on disk, native float64 in memory.
    assert residual.values.dtype == np.float64 and residual.values.dtype.isnative
    raw = np.load(keck_dir / "Centroid_n0088.npy")
    assert raw.dtype.byteorder == ">"
    np.testing.assert_array_equal(residual.values, raw.astype(np.float64))


def test_keck_rebuild_options_use_centroid_and_commands(keck_dir: Path) -> None:
    rebuilt = load_keck(keck_dir, sign=-1, gain=0.6)
    residual = np.load(keck_dir / "Centroid_n0088.npy").astype(np.float64)
    commands = np.load(keck_dir / "Commands_n0088.npy").astype(np.float64)
    np.testing.assert_allclose(rebuilt.values, residual[1:] - 0.6 * commands[:-1], atol=1e-12)


def test_keck_default_directory_from_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    big_endian = np.arange(10.0, dtype=">f4").reshape(5, 2)
    np.save(tmp_path / "Centroid_n0001.npy", big_endian)
    np.save(tmp_path / "Commands_n0001.npy", big_endian)
    monkeypatch.setenv(KECK_DIR_ENV, str(tmp_path))
    assert keck_directory() == tmp_path
    # No OpenLoop file: the open loop is rebuilt with the defaults (sign +1, lag 1).
    ol = load_keck(night="n0001")
    np.testing.assert_array_equal(ol.values, big_endian[1:] + big_endian[:-1])


def test_keck_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(KECK_DIR_ENV, str(tmp_path / "absent"))
    with pytest.raises(FileNotFoundError, match=f"{KECK_DIR_ENV}=.* is not a folder"):
        load_keck()
    with pytest.raises(FileNotFoundError, match=f"does not exist; set {KECK_DIR_ENV}"):
        load_keck(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match=r"no Keck file Centroid_n0088\.npy"):
        load_keck(tmp_path, signal="residual")
    np.save(tmp_path / "Commands_n0088.npy", np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"shape \(5, 3\), expected \(n_frames, 2\)"):
        load_keck(tmp_path, signal="commands")
    with pytest.raises(ValueError, match="signal must be one of"):
        load_keck(tmp_path, signal="slopes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="apply to signal='open_loop' only"):
        load_keck(tmp_path, signal="residual", gain=0.6)


def test_keck_not_found_message_names_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(KECK_DIR_ENV, raising=False)
    missing = Path("/nonexistent/k")
    monkeypatch.setattr(lf.telemetry.keck, "shipped_keck_directory", lambda: missing)
    with pytest.raises(
        FileNotFoundError,
        match=f"copy .*/nonexistent/k.* is missing: reinstall .*set {KECK_DIR_ENV}",
    ):
        keck_directory()


def test_shipped_copy_is_the_default_and_matches_its_provenance(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(KECK_DIR_ENV, raising=False)
    folder = keck_directory()
    assert folder == shipped_keck_directory()
    assert folder.parent == Path(lf.telemetry.__file__).parent  # inside the package
    # The licence and provenance travel with the data; the README's checksums were taken
    # from the copy in the project's shared data folder, so a changed byte fails here.
    assert (folder / "LICENSE").read_text().startswith("MIT License")
    readme = (folder / "README.md").read_text()
    assert "aditya-sengupta/tip-tilt-control" in readme
    listed = dict(re.findall(r"\| (\w+_n0088\.npy) \|.*\| ([0-9a-f]{64}) \|", readme))
    assert sorted(listed) == ["Centroid_n0088.npy", "Commands_n0088.npy", "OpenLoop_n0088.npy"]
    for name, digest in listed.items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name
    assert load_keck().n_frames == 35805


def test_cli_telemetry_keck_uses_the_shipped_copy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from lqgfourier.cli import main

    monkeypatch.delenv(KECK_DIR_ENV, raising=False)
    monkeypatch.chdir(tmp_path)  # from any folder, nothing beside the repository needed
    assert main(["telemetry", "keck", "--out", "report", "-q"]) == 0
    out = capsys.readouterr().out
    assert "| on-sky |" in out and "| pfc |" in out and "| eof |" in out
    assert (tmp_path / "report" / "report.md").is_file()
    # A folder that happens to be called keck is still reachable as a path.
    (tmp_path / "keck").mkdir()
    assert main(["telemetry", "./keck", "--out", "other", "-q"]) == 2
    assert "no Keck file Centroid_n0088.npy" in capsys.readouterr().err


# -- load_modes -----------------------------------------------------------------------------


def _write_idl_sav(path: Path, name: str, array: np.ndarray) -> None:
    """Write one float64 array as an IDL SAVE file (XDR records, as scipy.io.readsav reads)."""

    def record(rectype: int, body: bytes, offset: int) -> bytes:
        nextrec = offset + 16 + len(body)  # type, next offset (low, high), 4 unused bytes
        return struct.pack(">iIIi", rectype, nextrec, 0, 0) + body

    def xdr_string(text: str) -> bytes:
        raw = text.encode()
        return struct.pack(">i", len(raw)) + raw + b"\0" * (-len(raw) % 4)

    data = np.ascontiguousarray(array, dtype=">f8")
    dims = list(reversed(data.shape)) + [0] * (8 - data.ndim)  # IDL order, 8 slots
    body = xdr_string(name.upper()) + struct.pack(">ii", 5, 4)  # DOUBLE, array flag
    body += struct.pack(">iiiiiiii", 8, 0, data.nbytes, data.size, data.ndim, 0, 0, 8)
    body += struct.pack(">8i", *dims) + struct.pack(">i", 7) + data.tobytes()
    out = b"SR\x00\x04"
    out += record(2, body, len(out))
    out += record(6, b"", len(out))
    path.write_bytes(out)


def test_load_npy_and_npz(tmp_path: Path) -> None:
    values = np.random.default_rng(1).normal(size=(30, 3))
    np.save(tmp_path / "a.npy", values)
    m = load_modes(tmp_path / "a.npy", dt=1e-3, names=("a", "b", "c"), unit="arcsec")
    np.testing.assert_array_equal(m.values, values)
    assert (m.dt, m.names, m.unit) == (1e-3, ("a", "b", "c"), "arcsec")
    np.savez(tmp_path / "b.npz", first=values, second=values[:, :1])
    assert load_modes(tmp_path / "b.npz", dt=1e-3, key="second").n_modes == 1
    with pytest.raises(ValueError, match=r"several arrays \['first', 'second'\]; choose one"):
        load_modes(tmp_path / "b.npz", dt=1e-3)
    with pytest.raises(ValueError, match="has no array 'third'"):
        load_modes(tmp_path / "b.npz", dt=1e-3, key="third")


def test_load_transpose_and_one_dimensional(tmp_path: Path) -> None:
    np.save(tmp_path / "t.npy", np.arange(20.0).reshape(2, 10))
    m = load_modes(tmp_path / "t.npy", dt=1.0, transpose=True)
    assert m.values.shape == (10, 2)
    np.testing.assert_array_equal(m.values[:, 1], np.arange(10.0, 20.0))
    np.save(tmp_path / "one.npy", np.arange(5.0))
    assert load_modes(tmp_path / "one.npy", dt=1.0).values.shape == (5, 1)


def test_load_fits_image_and_table(tmp_path: Path) -> None:
    fits = pytest.importorskip("astropy.io.fits")
    values = np.random.default_rng(2).normal(size=(40, 2)).astype(">f4")
    fits.PrimaryHDU(values).writeto(tmp_path / "tt.fits")
    m = load_modes(tmp_path / "tt.fits", dt=1e-3)
    np.testing.assert_array_equal(m.values, values.astype(np.float64))
    table = fits.BinTableHDU.from_columns(
        [
            fits.Column(name="TIP", format="D", array=values[:, 0]),
            fits.Column(name="TILT", format="D", array=values[:, 1]),
        ],
        name="TT",
    )
    fits.HDUList([fits.PrimaryHDU(), table]).writeto(tmp_path / "table.fits")
    m = load_modes(tmp_path / "table.fits", dt=1e-3)  # the first HDU with data
    np.testing.assert_allclose(m.values, values, rtol=0, atol=0)
    assert load_modes(tmp_path / "table.fits", dt=1e-3, key="TT").n_modes == 2
    with pytest.raises(ValueError, match="has no HDU 'NOPE'"):
        load_modes(tmp_path / "table.fits", dt=1e-3, key="NOPE")


def test_load_fits_without_astropy_is_explained(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import builtins

    real_import = builtins.__import__

    def no_astropy(name: str, *args: object, **kwargs: object):
        if name.startswith("astropy"):
            raise ImportError("no astropy")
        return real_import(name, *args, **kwargs)

    (tmp_path / "x.fits").write_bytes(b"")
    monkeypatch.setattr(builtins, "__import__", no_astropy)
    with pytest.raises(ValueError, match="reading FITS needs astropy: pip install astropy"):
        load_modes(tmp_path / "x.fits", dt=1e-3)


def test_load_hdf5(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    values = np.random.default_rng(3).normal(size=(25, 2))
    with h5py.File(tmp_path / "tt.h5", "w") as handle:
        handle["telemetry/tt"] = values
        handle["telemetry/time"] = np.arange(25.0)
    m = load_modes(tmp_path / "tt.h5", dt=1e-3, key="/telemetry/tt")
    np.testing.assert_array_equal(m.values, values)
    with pytest.raises(ValueError, match="several datasets"):
        load_modes(tmp_path / "tt.h5", dt=1e-3)


def test_load_idl_sav(tmp_path: Path) -> None:
    values = np.random.default_rng(4).normal(size=(12, 2))
    _write_idl_sav(tmp_path / "tt.sav", "tt", values)
    m = load_modes(tmp_path / "tt.sav", dt=1e-3)  # the only variable
    np.testing.assert_array_equal(m.values, values)
    assert load_modes(tmp_path / "tt.sav", dt=1e-3, key="TT").n_frames == 12
    with pytest.raises(ValueError, match="has no variable 'other'"):
        load_modes(tmp_path / "tt.sav", dt=1e-3, key="other")
    (tmp_path / "bad.sav").write_bytes(b"not idl")
    with pytest.raises(ValueError, match=r"not a readable IDL \.sav file"):
        load_modes(tmp_path / "bad.sav", dt=1e-3)


def test_load_idl_structure_field() -> None:
    # scipy ships IDL test files; struct_arrays.sav has arrays.b = [4, 5, 6, 7] (float32),
    # as scipy's own test_idl.py asserts.
    import scipy.io

    path = Path(scipy.io.__file__).parent / "tests" / "data" / "struct_arrays.sav"
    if not path.is_file():
        pytest.skip("scipy installed without its test data")
    m = load_modes(path, dt=1e-3, key="arrays.b")
    np.testing.assert_array_equal(m.values[:, 0], [4.0, 5.0, 6.0, 7.0])
    with pytest.raises(ValueError, match="has no field 'z'"):
        load_modes(path, dt=1e-3, key="arrays.z")


@pytest.mark.parametrize(
    ("array", "message"),
    [
        (np.zeros((4, 3, 2)), r"shape \(4, 3, 2\); modal telemetry must be \(n_frames, n_modes\)"),
        (np.zeros(()), r"shape \(\); modal telemetry"),
        (np.array([[1.0], [np.inf]]), "NaN or infinite"),
        (np.array(["a", "b"]), "not a numeric array"),
    ],
)
def test_load_wrong_shape_or_content(tmp_path: Path, array: np.ndarray, message: str) -> None:
    np.save(tmp_path / "bad.npy", array)
    with pytest.raises(ValueError, match=message):
        load_modes(tmp_path / "bad.npy", dt=1e-3)


def test_load_modes_other_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_modes(tmp_path / "missing.npy", dt=1e-3)
    (tmp_path / "data.csv").write_text("1,2\n")
    with pytest.raises(ValueError, match=r"cannot tell the format of data\.csv"):
        load_modes(tmp_path / "data.csv", dt=1e-3)
    np.save(tmp_path / "a.npy", np.zeros((3, 2)))
    with pytest.raises(ValueError, match="dt must be > 0"):
        load_modes(tmp_path / "a.npy", dt=0.0)
    with pytest.raises(ValueError, match="key= does not apply"):
        load_modes(tmp_path / "a.npy", dt=1e-3, key="x")
    (tmp_path / "corrupt.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match=r"corrupt\.npy is corrupt \(not a valid \.npy file\)"):
        load_modes(tmp_path / "corrupt.npy", dt=1e-3)
