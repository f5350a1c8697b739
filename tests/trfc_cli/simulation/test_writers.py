"""Simulated logs on disk: read back with the mcap library's own reader and with pandas."""

import json

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from trfc.errors import OutputExistsError, UsageError
from trfc.simulation.scenarios import SCENARIOS
from trfc.simulation.simulate import SensorSettings, SimulationSettings, simulate_drive
from trfc.simulation.vehicle import PRESETS
from trfc.simulation.writers import START_TIME_NS, TOPICS, write_drive


@pytest.fixture(scope="module")
def paper_drive():
    sc = SCENARIOS["paper"]
    settings = SimulationSettings(profile=sc.profile, duration_s=sc.duration_s, seed=4)
    return simulate_drive(PRESETS["paper"], settings)


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_mcap_reads_back_with_the_mcap_reader(tmp_path, paper_drive, encoding):
    path = tmp_path / "paper.mcap"
    assert write_drive(paper_drive, path, encoding=encoding, scenario="paper") == [path]
    values: dict[str, list[float]] = {}
    times: dict[str, list[int]] = {}
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        for channel in summary.channels.values():
            assert (
                channel.metadata["unit"]
                == paper_drive.signals[channel.metadata["canonical_name"]].unit
            )
        if encoding == "ros2":
            decoded = (
                (ch.topic, msg.log_time, m.data) for _, ch, msg, m in reader.iter_decoded_messages()
            )
        else:
            decoded = (
                (ch.topic, msg.log_time, json.loads(msg.data)["data"])
                for _, ch, msg in reader.iter_messages()
            )
        for topic, log_time, value in decoded:
            values.setdefault(topic, []).append(value)
            times.setdefault(topic, []).append(log_time)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    # the curve signals are in realistic drives only
    assert set(values) == {TOPICS[name] for name in paper_drive.signals}
    for name, sig in paper_drive.signals.items():
        # float64 in CDR and Python's shortest repr in JSON both round-trip exactly.
        np.testing.assert_array_equal(values[TOPICS[name]], sig.values)
        got_s = (np.array(times[TOPICS[name]]) - START_TIME_NS) / 1e9
        np.testing.assert_allclose(got_s, sig.time_s, atol=0.5e-9)  # rounded to whole ns
    meta = metadata["trfc.simulation"]
    segments = json.loads(meta["segments"])
    assert [s["mu"] for s in segments] == [0.8, 0.2]
    assert segments[0]["f0_steer_hz"] == pytest.approx(2.0019, abs=1e-4)
    assert json.loads(meta["vehicle"])["steering"]["gs"] == 15.9
    assert meta["scenario"] == "paper"


def test_csv_reads_back_with_pandas(tmp_path):
    settings = SimulationSettings(
        profile=SCENARIOS["snow"].profile,
        duration_s=3.0,
        seed=2,
        sensors=SensorSettings(common_clock_hz=500.0),
    )
    drive = simulate_drive(PRESETS["paper"], settings)
    path = tmp_path / "snow.csv"
    written = write_drive(drive, path)
    assert written == [path, tmp_path / "snow.meta.json"]
    frame = pd.read_csv(path)
    assert list(frame.columns) == ["time [s]"] + [
        f"{s.name} [{s.unit}]" for s in drive.signals.values()
    ]
    np.testing.assert_allclose(frame["time [s]"], drive.signals["speed"].time_s, atol=0.5e-9)
    for sig in drive.signals.values():
        # Written with 9 significant digits.
        np.testing.assert_allclose(
            frame[f"{sig.name} [{sig.unit}]"], sig.values, rtol=1e-8, atol=1e-12
        )
    meta = json.loads((tmp_path / "snow.meta.json").read_text())
    assert meta["segments"][0]["mu"] == 0.2


def test_csv_needs_one_clock(tmp_path, paper_drive):
    with pytest.raises(UsageError, match="CSV needs all signals on one clock"):
        write_drive(paper_drive, tmp_path / "x.csv")
    assert list(tmp_path.iterdir()) == []


def test_existing_output_is_kept_unless_forced(tmp_path, paper_drive):
    path = tmp_path / "paper.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(OutputExistsError, match=r"paper\.mcap exists; pass --force to replace it"):
        write_drive(paper_drive, path)
    assert path.read_bytes() == b"precious"
    write_drive(paper_drive, path, force=True)
    assert path.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert [p.name for p in tmp_path.iterdir()] == ["paper.mcap"]  # no temporary left over


def test_unknown_extension(tmp_path, paper_drive):
    with pytest.raises(
        UsageError, match=r"log\.bag: unknown output type '\.bag'; use \.mcap or \.csv"
    ):
        write_drive(paper_drive, tmp_path / "log.bag")
