"""MATLAB v7.3 (HDF5) files from Python: each fixture h5py wrote in MATLAB's layout reads to the same array as
its v5 twin (scipy.io.savemat), for every class, compressed and not. The wheel must be built with the `hdf5`
feature; the test skips, saying so, when it was not, unless CODEDCAM_EXPECT_HDF5 is set (as .ci/run does),
in which case a missing feature fails it."""

import os
import pathlib

import numpy as np
import pytest

import codedcam

FIXTURES = pathlib.Path(__file__).resolve().parents[2] / "codedcam-io" / "tests" / "fixtures" / "mat"

needs_hdf5 = pytest.mark.skipif(
    "hdf5" not in codedcam.features() and not os.environ.get("CODEDCAM_EXPECT_HDF5"),
    reason="the extension was built without the hdf5 feature (maturin build --features hdf5)",
)


@needs_hdf5
@pytest.mark.parametrize("kind", ["uint8", "uint16", "single", "double", "logical"])
@pytest.mark.parametrize("compression", ["", "_deflate"])
def test_v73_reads_as_its_v5_twin(kind, compression):
    for var in ["frame", "video"]:
        v73 = codedcam.load_array(FIXTURES / f"v73_{kind}{compression}.mat", var=var)
        v5 = codedcam.load_array(FIXTURES / f"v5_{kind}.mat", var=var)
        assert v73.dtype == v5.dtype and v73.shape == v5.shape
        np.testing.assert_array_equal(v73, v5)
        assert v73.size > 1


@needs_hdf5
def test_hostile_v73_files_raise_cleanly(tmp_path):
    hostile = FIXTURES / "v73_hostile.mat"
    for var, message in [("wrong", "class uint8 but stores f64"), ("badlogical", "holds 7"),
                         ("strange", "of class unknown"), ("huge", "more than the limit")]:
        with pytest.raises(OSError, match=message):
            codedcam.load_array(hostile, var=var)
    with pytest.raises(OSError):
        codedcam.load_video(FIXTURES / "v73_huge.mat")
    data = (FIXTURES / "v73_double_deflate.mat").read_bytes()
    cut = tmp_path / "cut.mat"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(OSError, match="cut.mat"):
        codedcam.load_array(cut)


def test_without_the_feature_a_v73_file_names_it():
    if "hdf5" in codedcam.features():
        pytest.skip("this build has the hdf5 feature")
    with pytest.raises(OSError, match="hdf5"):
        codedcam.load_array(FIXTURES / "v73_uint8.mat")
