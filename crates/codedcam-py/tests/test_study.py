"""codedcam.study runs the CLI's studies: the same rows as `codedcam study`'s results.csv, the same files."""

import csv
import os

import pytest

import codedcam
from conftest import run

# The columns that differ from run to run.
TIMED = {"seconds"}


def read_csv(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        return header, list(r)


def same(value, text):
    """Whether a returned value is the CSV's text: the same number (floats are written round-trip exact)
    or the same text."""
    if isinstance(value, float):
        return float(text) == value
    return str(value) == text


def test_quick_bump_length_rows_equal_the_cli_results_csv(tmp_path):
    cli_dir, py_dir = tmp_path / "cli", tmp_path / "py"
    run("study", "bump-length", "--quick", "-o", cli_dir)
    rows = codedcam.study("bump-length", quick=True, output=py_dir)
    header, cli_rows = read_csv(cli_dir / "results.csv")
    assert header == ["scene", "bump", "sigma", "psnr", "ssim", "rmse", "seconds"]
    assert len(rows) == len(cli_rows) == 16  # 2 scenes x 4 bumps x 2 sigmas
    for got, want in zip(rows, cli_rows):
        assert list(got) == header
        assert isinstance(got["scene"], str) and isinstance(got["bump"], int)
        assert isinstance(got["psnr"], float) and isinstance(got["seconds"], float)
        for column, text in zip(header, want):
            if column not in TIMED:
                assert same(got[column], text), f"{column}: {got[column]!r} vs the CLI's {text}"
    # The study folder holds what the CLI writes, with the same configuration.
    for f in ["results.csv", "results.md", "psnr.png", "montage.png", "config.toml", ".codedcam-study"]:
        assert (py_dir / f).is_file(), f
    assert (py_dir / "config.toml").read_text() == (cli_dir / "config.toml").read_text()
    # The Python folder's CSV holds the rows returned.
    _, py_rows = read_csv(py_dir / "results.csv")
    assert len(py_rows) == len(rows)
    for got, want in zip(rows, py_rows):
        assert all(same(v, t) for v, t in zip(got.values(), want)), (got, want)


def test_config_videos_and_resume(tmp_path):
    out = tmp_path / "o"
    video = "scene:zoom:9x32x32"
    first = codedcam.study("bump-length", [video], quick=True, output=out)
    assert len(first) == 8 and {r["scene"] for r in first} == {video}
    # A run of the same configuration in the same folder resumes: nothing is run again.
    csv_before = (out / "results.csv").read_text()
    again = codedcam.study("bump-length", config=out / "config.toml", output=out)
    assert again == first
    assert (out / "results.csv").read_text() == csv_before
    # The CLI resumes the folder Python wrote (the same folder format).
    p = run("study", "bump-length", "--config", out / "config.toml", "-o", out)
    assert "8 rows done, 0 to run" in p.stderr
    # Without an output folder nothing is left behind, and the rows are the same but for the times.
    untimed = [{k: v for k, v in r.items() if k not in TIMED} for r in first]
    temp = codedcam.study("bump-length", [video], quick=True)
    assert [{k: v for k, v in r.items() if k not in TIMED} for r in temp] == untimed


def test_bad_requests_raise_and_touch_nothing(tmp_path):
    with pytest.raises(ValueError, match="unknown study 'fancy'"):
        codedcam.study("fancy")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="not a study folder"):
        codedcam.study("bump-length", quick=True, output=foreign)
    assert os.listdir(foreign) == ["notes.txt"]
    with pytest.raises(ValueError, match="too short"):
        codedcam.study("bump-length", ["scene:mix:4x32x32"], quick=True, output=tmp_path / "short")
    assert not (tmp_path / "short").exists()
    with pytest.raises(OSError):
        codedcam.study("bump-length", config=tmp_path / "missing.toml")
    assert codedcam.STUDIES == ["bump-length", "sampling", "methods", "noise", "dictionary", "patch-size"]
