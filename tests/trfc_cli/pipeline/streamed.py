"""What a log analysed block by block must share with its one-pass analysis."""

import numpy as np
from trfc.pipeline.analyze import Analysis


def assert_same_analysis(whole: Analysis, streamed: Analysis) -> None:
    """`streamed` gives `whole`'s results: flags exactly, numbers to float round-off.

    The anti-alias filter's runs are cut at the blocks (4 s of overlap): the clocks agree to
    float round-off (about 1e-15 relative), which the fits' window sums carry into f0 and μ
    at about 1e-13 relative or 1e-12 absolute (measured on the CSV and MCAP test logs);
    1e-9 leaves room.
    """
    assert streamed.log.sources == whole.log.sources
    assert streamed.input_sha256 == whole.input_sha256
    assert streamed.table.columns.tolist() == whole.table.columns.tolist()
    for column in whole.table.columns:
        a, b = whole.table[column].to_numpy(), streamed.table[column].to_numpy()
        if a.dtype.kind != "f":
            np.testing.assert_array_equal(b, a, err_msg=column)  # flags, fusion modes
            continue
        np.testing.assert_array_equal(np.isnan(b), np.isnan(a), err_msg=column)
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12, err_msg=column)
    for name, sub in whole.identification.subsystems.items():
        other = streamed.identification.subsystems[name]
        assert other.clock_start_s == sub.clock_start_s
        assert other.gaps == sub.gaps
        assert other.arx_order == sub.arx_order
        assert other.input_delay_s == sub.input_delay_s
        for a, b in ((sub.current, other.current), (sub.speed, other.speed)):
            scale = np.nanmax(np.abs(a))
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-13 * scale)
