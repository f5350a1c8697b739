"""`mcap_records.gather`: its strided path for records of one length (issue 16) takes the same
bytes as the general fancy-indexed path, at any alignment and up to the buffer's end."""

import numpy as np
import pytest
from trfc.parsers import mcap_records
from trfc.parsers.mcap_records import gather


def _generic(buf, offsets, dtype):
    size = np.dtype(dtype).itemsize
    return np.array([buf[o : o + size].view(dtype)[0] for o in offsets.tolist()], dtype=dtype)


@pytest.mark.parametrize("dtype", ["<f8", "<u8", "<u2", "<i4", ">f8"])
@pytest.mark.parametrize("first", [0, 3])
def test_equal_steps_give_the_generic_values(dtype, first):
    buf = np.random.default_rng(4).integers(0, 256, 4003, dtype=np.uint8)
    size = np.dtype(dtype).itemsize
    step = 43
    offsets = np.arange(first, buf.size - size + 1, step, dtype=np.int64)
    np.testing.assert_array_equal(gather(buf, offsets, dtype), _generic(buf, offsets, dtype))
    assert mcap_records._common_step(offsets) == step


def test_uneven_or_overlapping_offsets_take_the_general_path():
    buf = np.random.default_rng(5).integers(0, 256, 500, dtype=np.uint8)
    uneven = np.array([0, 43, 90, 129], dtype=np.int64)
    overlapping = np.arange(0, 400, 4, dtype=np.int64)  # 4-byte steps, 8-byte values
    single = np.array([17], dtype=np.int64)
    for offsets in (uneven, overlapping, single):
        np.testing.assert_array_equal(gather(buf, offsets, "<f8"), _generic(buf, offsets, "<f8"))
    assert mcap_records._common_step(uneven) is None
