"""CLI behaviour and recordings: a full in-process day, replay, JSON export, bad inputs."""
from __future__ import annotations

import dataclasses
import json
import random
import subprocess
import sys

import pytest
from mcap.reader import make_reader

from thermalsim.cli import main
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as ei:
        main(["--help"])
    assert ei.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("run", "replay", "export-json", "validate"):
        assert cmd in out


@pytest.mark.parametrize("name", ["winter-day", "summer-day"])
def test_full_bundled_day_in_process(name, tmp_path):
    sc = load_scenario(name)
    if sc.season == "summer":
        # the paper's summer schedule over-cools (docs/pitfalls.md §3), so no fan would ever run;
        # the original code's 24-h u = 30 degC schedule makes the rooms warm enough for SPOT fans
        sc = dataclasses.replace(sc, controller="schedule-original")
    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    run = load_run(path)
    assert run.complete and run.n_ticks == 2880
    assert run.occupied.any()                                 # real occupancy reached the plant
    assert (run.power_kw >= 0).all() and run.power_kw.sum() > 0
    if sc.season == "winter":
        assert run.heater_duty.max() > 0 and run.fan_speed_m_s.max() == 0
    else:
        assert run.fan_speed_m_s.max() > 0 and run.heater_duty.max() == 0
    # SPOT acts only on actual occupancy
    assert not ((run.heater_duty > 0) & (run.occupied == 0)).any()
    assert not ((run.fan_speed_m_s > 0) & (run.occupied == 0)).any()


def test_replay_and_export(tmp_path, make_scenario, capsys):
    sc = load_scenario(make_scenario("rep", hours=1.0))
    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    assert main(["replay", str(path), "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "energy" in out and "kWh" in out and "discomfort" in out
    kpis = json.loads((tmp_path / "rep" / "kpis.json").read_text())
    assert kpis                                                 # written next to the plot
    assert (tmp_path / "rep" / "plot.png").stat().st_size > 10_000
    dst = tmp_path / "json.mcap"
    assert main(["export-json", str(path), str(dst)]) == 0
    with open(dst, "rb") as fh:
        reader = make_reader(fh)
        n = 0
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            body = json.loads(message.data)
            assert body["schema"] == schema.name
            n += 1
    assert n == len(read_recording(path)[0])


def test_weather_gap_is_refused_naming_the_hours(tmp_path):
    bad = tmp_path / "july.toml"
    bad.write_text("""
[run]
name = "july"
start_date = 2016-07-15
season = "summer"
[weather]
source = "kitchener-waterloo-2016-07"
[controller]
kind = "schedule"
""")
    proc = subprocess.run([sys.executable, "-m", "thermalsim", "validate", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "kitchener-waterloo-2016-07" in proc.stderr and "2016-07-15" in proc.stderr and "missing" in proc.stderr


def test_bad_scenario_exits_2_naming_file_and_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[run]\nname = "x"\nstart_date = 2016-01-15\nseason = "winter"\n[weather]\nsource = "kitchener-waterloo-2016-01"\n'
                   '[controller]\nkind = "magic"\n')
    proc = subprocess.run([sys.executable, "-m", "thermalsim", "run", str(bad), "--in-process"], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "controller.kind" in proc.stderr


def test_batched_mcap_writes_give_the_same_bytes(tmp_path):
    """McapRecorder.write_many (the logger's path) = write() message by message, byte for byte,
    across chunk boundaries."""
    from thermalsim.protocols import SpotCommand, WeatherActual, encode
    from thermalsim.recording.writer import McapRecorder

    def messages():
        for k in range(300):
            yield ("thermalsim/r/weather/actual", WeatherActual,
                   encode(WeatherActual(run_id="r", tick=k, sim_time_s=30 * k, source="weather", t_out_c=-3.0 + k / 7)),
                   30 * k)
            yield ("thermalsim/r/spot/room1/command", SpotCommand,
                   encode(SpotCommand(run_id="r", tick=k, sim_time_s=30 * k, source="spot-room1", room_id="room1",
                                      fan_speed_m_s=0.0, heater_duty=k / 300, mode="heater")), 30 * k)
            if k >= 150 and k % 3 == 0:       # a channel first seen mid-batch, mid-run
                yield ("thermalsim/r/spot/room2/command", SpotCommand,
                       encode(SpotCommand(run_id="r", tick=k, sim_time_s=30 * k, source="spot-room2", room_id="room2",
                                          fan_speed_m_s=0.0, heater_duty=0.5, mode="heater")), 30 * k)

    paths = []
    for how in ("one", "many", "many-prefixed"):
        rec = McapRecorder(tmp_path / f"{how}.mcap", library="test", flush_every_ticks=7)
        rec._writer._Writer__chunk_size = 2000          # small chunks: the size limit is crossed too
        batch = list(messages())
        random.Random(3).shuffle(batch)                 # times out of order within a batch, too
        for k in range(0, len(batch), 10):
            part = batch[k:k + 10]
            if how == "one":
                for m in part:
                    rec.write(*m)
            elif how == "many":
                rec.write_many(part)
            else:                                       # the logger's call: suffixes under the run's prefix
                rec.write_many([(t.removeprefix("thermalsim/r/"), *rest) for t, *rest in part], prefix="thermalsim/r/")
            rec.tick_done(k // 2)
        paths.append(rec.finish("complete"))
    assert paths[0].read_bytes() == paths[1].read_bytes() == paths[2].read_bytes()
    msgs, _meta, finished = read_recording(paths[1])
    assert finished and len(msgs) == 650


def test_the_one_compressor_writer_writes_the_library_writers_bytes():
    """The recorder's mcap writer (one zstd compressor for every chunk) writes, for the same
    records, the bytes of mcap's own Writer: many chunks (the size limit crossed), message
    indexes, statistics, summary; and the file reads back."""
    import io

    import mcap
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    from thermalsim.recording.writer import _FINALIZE_CHUNK_OF, _OneCompressorWriter, mcap_writer

    def write(cls):
        out = io.BytesIO()
        w = cls(out, compression=CompressionType.ZSTD, chunk_size=3000)
        w.start(profile="", library="test")
        sid = w.register_schema(name="s", encoding="jsonschema", data=b"{}")
        cids = [w.register_channel(topic=f"t/{i}", message_encoding="msgpack", schema_id=sid) for i in range(3)]
        rng = random.Random(7)
        for k in range(400):
            payload = bytes(rng.randrange(0, 4) for _ in range(rng.randrange(10, 200)))
            w.add_message(channel_id=cids[k % 3], log_time=30 * k, publish_time=30 * k, data=payload, sequence=k)
        w.finish()
        return out.getvalue()

    ours, theirs = write(_OneCompressorWriter), write(Writer)
    assert ours == theirs
    assert len(list(make_reader(io.BytesIO(ours)).iter_messages())) == 400
    assert len(make_reader(io.BytesIO(ours)).get_summary().chunk_indexes) > 5
    # the recorder uses it where this mcap's chunk code is the one it repeats
    assert isinstance(mcap_writer(io.BytesIO()), _OneCompressorWriter) == (mcap.__version__ in _FINALIZE_CHUNK_OF)
