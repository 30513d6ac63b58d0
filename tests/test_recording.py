"""Episode recordings (rerun) and videos: read back with rerun's own reader, one row per step, the
static scene, events, determinism, and that recording does not change the episode."""

import io
import json
import math

import imageio.v3 as iio
import numpy as np
import pytest
import rerun as rr

from saccl.config import ConfigError, from_dict
from saccl.review import video
from saccl.review.recording import (
    EpisodeLogger,
    RecordingConfig,
    RerunRecorder,
    entity_row_counts,
    read_recording,
)
from saccl.review.video import VideoRecorder, mp4_available
from saccl.task.env import RadSearchEnv
from saccl.task.scenario import Case, Obstacle

SMALL = (96, 96)  # frames in tests: content is checked in test_rendering.py, here only that they arrive

STATE = [  # logged at reset and after every step
    "/world/robot",
    "/world/path",
    "/world/ranges",
    "/detector/counts",
    "/detector/reading_cpm",
    "/detector/expected_cpm",
    "/episode/distance_m",
    "/episode/collisions",
    "/world/estimate/particles",
    "/world/estimate/mean",
    "/world/estimate/region95",
    "/estimate/error_m",
    "/estimate/intensity_cpm",
    "/estimate/ess",
]
TRANSITION = [  # logged after every step
    "/world/action",
    "/drive/speed_m_s",
    "/drive/speed_tier",
    "/reward/success",
    "/reward/rise",
    "/reward/new_max",
    "/reward/obstacle",
    "/reward/time",
    "/reward/total",
    "/episode/return",
]
STATIC = [
    "/world",
    "/world/arena/floor",
    "/world/arena/walls",
    "/world/obstacles/known",
    "/world/obstacles/unknown",
    "/world/source",
    "/world/source/success_radius",
    "/world/start",
    "/world/robot/body/boxes",
    "/case",
]


def make_case(**kw) -> Case:
    d = dict(
        arena=(20.0, 20.0),
        source_xy=(10.0, 8.0),
        intensity_cpm=5520.0,
        background_cpm=20.0,
        start_xy=(10.0, 2.0),
        start_yaw=math.pi / 2,
        success_radius_m=0.5,
        max_steps=5,
        dwell_s=1.0,
        obstacles=(
            Obstacle(center=(4.0, 12.0), size=(2.0, 2.0), mu_per_m=10.0, known=True, name="shelf"),
            Obstacle(center=(15.0, 12.0), size=(1.0, 3.0), yaw=0.5, mu_per_m=20.0, known=False, name="crate"),
        ),
    )
    d.update(kw)
    return Case.from_dict(d)


def run(env, case, actions, seed=0):
    """Reset to ``case`` and step ``actions`` until the episode ends; returns rewards and infos."""
    _, info = env.reset(seed=seed, options={"case": case})
    rewards, infos = [], [info]
    for a in actions:
        _, r, terminated, truncated, info = env.step(np.asarray(a, dtype=np.float32))
        rewards.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    return rewards, infos


def scalar_values(content, entity):
    return [row["Scalars:scalars"][0] for row in content[entity] if not row["static"]]


# ---------------------------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    "field,value",
    [
        ("frames_every", -1),
        ("frames_every", 1.5),
        ("jpeg_quality", 0),
        ("jpeg_quality", 101),
        ("frame_size", (8, 480)),
        ("frame_size", (480,)),
        ("application_id", ""),
    ],
)
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field):
        RecordingConfig(**{field: value})


def test_config_loads_from_a_dict_and_rejects_unknown_keys():
    cfg = from_dict(RecordingConfig, {"frames_every": 5, "chase_camera": True, "frame_size": [240, 320]})
    assert cfg.frames_every == 5 and cfg.chase_camera and cfg.frame_size == (240, 320)
    with pytest.raises(ConfigError):
        from_dict(RecordingConfig, {"frames_evry": 5})


# ---------------------------------------------------------------------------------------------- content
@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One truncated episode (5 steps) with frames every 2nd step and the chase camera."""
    out = tmp_path_factory.mktemp("rec")
    cfg = RecordingConfig(frames_every=2, chase_camera=True, frame_size=SMALL, jpeg_quality=60)
    env = RerunRecorder(RadSearchEnv("fixed"), out, config=cfg)
    rewards, infos = run(env, make_case(), [(0.0, 1.0)] * 2 + [(1.0, 0.0), (0.0, 0.0), (-1.0, -1.0)])
    env.close()
    return env.last_recording_path, rewards, infos


def test_recording_has_the_entities_with_one_row_per_step(recorded):
    path, rewards, infos = recorded
    assert path.name == "episode_00000.rrd" and path.exists()
    steps = infos[-1]["steps"]
    assert steps == 5 and infos[-1]["steps"] == len(rewards)
    counts = entity_row_counts(path, static=False)
    for e in STATE:
        assert counts.get(e) == steps + 1, e
    for e in TRANSITION:
        assert counts.get(e) == steps, e
    assert counts["/ranges/range_m"] == steps + 1
    assert counts["/camera/topdown"] == counts["/camera/chase"] == len(range(0, steps + 1, 2))
    assert counts["/world/region"] == 1  # logged when it changes
    static = entity_row_counts(path, static=True)
    for e in STATIC:
        assert static.get(e) == 1, e
    assert not set(static) & set(TRANSITION) - {"/world/action"}  # only styles are static


def test_recording_footer_and_timelines(recorded):
    path, _, _ = recorded
    summary = rr.chunk.RrdReader(str(path)).store().summary()  # needs the footer written on close
    assert "/world/robot" in summary
    for line in summary.splitlines():
        if line.startswith("/detector/reading_cpm"):
            assert "sim_time" in line and "step" in line
            assert "log_time" not in line


def test_recorded_values_match_the_episode(recorded):
    path, rewards, infos = recorded
    content = read_recording(path)
    np.testing.assert_allclose(scalar_values(content, "/reward/total"), rewards)
    np.testing.assert_allclose(scalar_values(content, "/episode/return"), np.cumsum(rewards))
    np.testing.assert_allclose(
        scalar_values(content, "/detector/reading_cpm"), [i["reading_cpm"] for i in infos]
    )
    np.testing.assert_allclose(scalar_values(content, "/detector/counts"), [i["counts"] for i in infos])
    np.testing.assert_allclose(
        scalar_values(content, "/detector/expected_cpm"), [i["expected_cpm"] for i in infos]
    )
    np.testing.assert_allclose(
        scalar_values(content, "/drive/speed_tier"), [i["speed_tier"] for i in infos[1:]]
    )
    for term in ("success", "rise", "new_max", "obstacle", "time"):
        np.testing.assert_allclose(
            scalar_values(content, f"/reward/{term}"), [i["reward_terms"][term] for i in infos[1:]]
        )
    ranges = [row["Scalars:scalars"] for row in content["/ranges/range_m"] if not row["static"]]
    assert all(len(r) == 8 for r in ranges)  # the env's default n_ranges
    assert [row["step"] for row in content["/world/robot"]] == list(range(6))
    sim_ns = [row["sim_time"] for row in content["/world/robot"]]
    assert np.array(sim_ns) / 1e9 == pytest.approx(range(6))  # 1 s per step
    # The robot's last logged position is the pose the env reported.
    last = content["/world/robot"][-1]["Transform3D:translation"][0]
    assert last[:2] == pytest.approx(infos[-1]["pose"][:2])
    # The path strip holds every pose so far.
    assert len(content["/world/path"][-1]["LineStrips3D:strips"][0]) == 6


def test_static_scene_tells_known_and_unknown_obstacles_apart(recorded):
    path, _, _ = recorded
    content = read_recording(path)
    known, unknown = content["/world/obstacles/known"][0], content["/world/obstacles/unknown"][0]
    assert len(known["Boxes3D:centers"]) == len(unknown["Boxes3D:centers"]) == 1
    assert known["Boxes3D:centers"][0][:2] == pytest.approx((4.0, 12.0))
    assert unknown["Boxes3D:half_sizes"][0] == pytest.approx((0.5, 1.5, 0.5))
    assert known["Boxes3D:colors"] != unknown["Boxes3D:colors"]
    assert unknown["Boxes3D:labels"] == ["crate: mu 20 m^-1"]
    assert content["/world/source"][0]["Points3D:positions"][0][:2] == pytest.approx((10.0, 8.0))
    assert len(content["/world/arena/walls"][0]["Boxes3D:centers"]) == 4
    assert Case.from_dict(json.loads(content["/case"][0]["TextDocument:text"][0])) == make_case()


def test_frames_are_jpeg_of_the_configured_size(recorded):
    path, _, _ = recorded
    content = read_recording(path)
    row = content["/camera/topdown"][0]
    blob = bytes(row["EncodedImage:blob"][0])
    assert blob[:2] == b"\xff\xd8"  # JPEG SOI
    assert iio.imread(io.BytesIO(blob), extension=".jpg").shape == (*SMALL, 3)
    assert [r["step"] for r in content["/camera/chase"]] == [0, 2, 4]


def test_events_report_start_collision_and_truncation(recorded):
    path, _, infos = recorded
    texts = [row["TextLog:text"][0] for row in read_recording(path)["/events"]]
    assert texts[0].startswith("start")
    assert texts[-1].startswith("truncated after 5 steps")
    hits = [bool(i["collision"]) for i in infos]
    onsets = sum(h and not prev for prev, h in zip([False, *hits], hits, strict=False))
    assert sum(t.startswith("collision") for t in texts) == onsets  # one per contact, not per step in it


def test_a_contact_is_one_collision_event(tmp_path):
    env = RerunRecorder(RadSearchEnv("fixed"), tmp_path, config=RecordingConfig(frames_every=0))
    case = make_case(start_xy=(10.0, 1.0), start_yaw=-math.pi / 2, max_steps=4)
    _, infos = run(env, case, [(0.0, -1.0)] * 3 + [(0.0, 1.0)])  # into the entrance wall, then away
    env.close()
    assert sum(i["collision"] for i in infos) >= 2  # in contact for several steps
    texts = [row["TextLog:text"][0] for row in read_recording(env.last_recording_path)["/events"]]
    assert sum(t.startswith("collision") for t in texts) == 1


def test_success_is_an_event(tmp_path):
    env = RerunRecorder(RadSearchEnv("fixed"), tmp_path, config=RecordingConfig(frames_every=0))
    case = make_case(start_xy=(10.0, 7.2), max_steps=20)
    _, infos = run(env, case, [(0.0, 1.0)] * 20)
    assert infos[-1]["is_success"]
    assert env.last_recording_path is not None  # finished on termination, before close()
    texts = [row["TextLog:text"][0] for row in read_recording(env.last_recording_path)["/events"]]
    assert texts[-1].startswith(f"success after {infos[-1]['steps']} steps")
    env.close()


# ---------------------------------------------------------------------------------------------- behaviour
def test_recordings_are_deterministic_without_wall_time(tmp_path):
    cfg = RecordingConfig(frames_every=1, frame_size=SMALL)
    actions = [(0.3, 1.0), (1.0, 0.2), (0.0, 0.0)]
    paths = []
    for k in range(2):
        env = RerunRecorder(RadSearchEnv("fixed"), tmp_path / str(k), config=cfg)
        run(env, make_case(), actions, seed=3)
        env.close()
        paths.append(env.last_recording_path)
    a, b = read_recording(paths[0]), read_recording(paths[1])
    assert a == b
    assert "/camera/topdown" in a


def test_wall_time_adds_a_log_time_timeline(tmp_path):
    env = RerunRecorder(
        RadSearchEnv("fixed"), tmp_path, config=RecordingConfig(frames_every=0, log_wall_time=True)
    )
    run(env, make_case(), [(0.0, 1.0)])
    env.close()
    row = read_recording(env.last_recording_path)["/detector/counts"][0]
    assert "log_time" in row


def test_recording_does_not_change_the_episode(tmp_path):
    actions = [(0.3, 1.0), (1.0, -0.2), (-0.5, 0.5), (0.0, 1.0)]
    plain = RadSearchEnv("unknown")
    wrapped = RerunRecorder(
        RadSearchEnv("unknown"), tmp_path, config=RecordingConfig(frames_every=1, frame_size=SMALL)
    )
    o1, _ = plain.reset(seed=11)
    o2, _ = wrapped.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    for a in actions:
        s1, s2 = plain.step(np.array(a)), wrapped.step(np.array(a))
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1:4] == s2[1:4]
    # The wrapper's reading of the ranges agrees with the observation's slice (index 5.., scaled by 3 m).
    wrapped.close()
    content = read_recording(wrapped.last_recording_path)
    last = [row for row in content["/ranges/range_m"] if not row["static"]][-1]["Scalars:scalars"]
    np.testing.assert_allclose(np.array(last) / 3.0, s2[0][5:13], atol=1e-6)


def test_record_every_and_names(tmp_path):
    names = lambda i, env: f"case_{i:02d}_{env.unwrapped.case.source_xy[0]:.0f}"  # noqa: E731
    env = RerunRecorder(
        RadSearchEnv("fixed"), tmp_path, config=RecordingConfig(frames_every=0), record_every=2, name_fn=names
    )
    for i in range(5):
        run(env, make_case(source_xy=(float(10 + i), 8.0), max_steps=2), [(0.0, 1.0)] * 2)
        assert env.recording is False
    env.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "case_00_10.rrd",
        "case_02_12.rrd",
        "case_04_14.rrd",
    ]
    assert env.last_recording_path == tmp_path / "case_04_14.rrd"


def test_reset_before_the_end_finishes_the_recording(tmp_path):
    env = RerunRecorder(RadSearchEnv("fixed"), tmp_path, config=RecordingConfig(frames_every=0))
    run(env, make_case(max_steps=50), [(0.0, 1.0)] * 2)  # stops after 2 of 50 steps
    assert env.recording
    env.reset(options={"case": make_case()})
    first = tmp_path / "episode_00000.rrd"
    assert env.last_recording_path == first
    rr.chunk.RrdReader(str(first)).store()  # complete: has its footer
    assert "cut short" in read_recording(first)["/events"][-1]["TextLog:text"][0]
    env.close()


def test_single_file_holds_one_subtree_per_episode(tmp_path):
    env = RerunRecorder(
        RadSearchEnv("fixed"),
        tmp_path,
        config=RecordingConfig(frames_every=0),
        name_fn=lambda i, e: f"case {i}",
        single_file="eval",
    )
    for _ in range(2):
        run(env, make_case(max_steps=3), [(0.0, 1.0)] * 3)
    env.close()
    assert [p.name for p in tmp_path.iterdir()] == ["eval.rrd"]
    counts = entity_row_counts(tmp_path / "eval.rrd")
    for root in ("/case\\ 0", "/case\\ 1"):
        assert counts[f"{root}/world/robot"] == 4
        assert counts[f"{root}/world/obstacles/known"] == 1


def test_bad_wrapper_arguments(tmp_path):
    with pytest.raises(ValueError, match="record_every"):
        RerunRecorder(RadSearchEnv("fixed"), tmp_path, record_every=0)
    env = RerunRecorder(
        RadSearchEnv("fixed"), tmp_path, config=RecordingConfig(frames_every=0), name_fn=lambda i, e: "a/b"
    )
    with pytest.raises(ValueError, match="path separators"):
        env.reset(seed=0)
    with pytest.raises(ValueError, match="renderer"):
        EpisodeLogger(rr.RecordingStream("t"), RadSearchEnv("fixed"), config=RecordingConfig(frames_every=1))


# ---------------------------------------------------------------------------------------------- video
def test_gif_has_one_frame_per_step(tmp_path):
    env = VideoRecorder(RadSearchEnv("fixed"), tmp_path, fps=4, fmt="gif", size=SMALL, keep_frames=True)
    _, infos = run(env, make_case(max_steps=4), [(0.0, 1.0)] * 4)
    assert env.last_video_path == tmp_path / "episode_00000.gif"
    frames = iio.imread(env.last_video_path, index=None)
    assert frames.shape == (infos[-1]["steps"] + 1, *SMALL, 3)
    assert not np.array_equal(frames[0], frames[-1])  # the robot moved
    assert iio.immeta(env.last_video_path, index=0)["duration"] == 250  # ms per frame at 4 fps
    env.close()


def test_mp4_without_imageio_ffmpeg_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "mp4_available", lambda: False)
    with pytest.raises(ImportError, match="imageio-ffmpeg"):
        VideoRecorder(RadSearchEnv("fixed"), tmp_path, fmt="mp4")


@pytest.mark.skipif(not mp4_available(), reason="MP4 needs imageio-ffmpeg")
def test_mp4_is_written(tmp_path):
    env = VideoRecorder(RadSearchEnv("fixed"), tmp_path, fps=4, fmt="mp4", size=SMALL)
    _, infos = run(env, make_case(max_steps=3), [(0.0, 1.0)] * 3)
    env.close()
    frames = iio.imread(env.last_video_path, index=None, plugin="FFMPEG")
    assert frames.shape[0] == infos[-1]["steps"] + 1 and frames.shape[1:3] == SMALL


def test_a_recording_shows_every_source(tmp_path):
    from saccl.task.scenario import Scenario

    scenario = Scenario.from_dict({"name": "multi", "source": {"count": [0, 3]}})
    env = RerunRecorder(RadSearchEnv(scenario), tmp_path, config=RecordingConfig(frames_every=0))
    d = make_case(max_steps=3).to_dict()
    del d["source_xy"], d["intensity_cpm"]
    d["sources"] = [
        {"xy": [10.0, 8.0], "intensity_cpm": 5520.0},
        {"xy": [3.0, 17.0], "intensity_cpm": 9000.0},
    ]
    run(env, Case.from_dict(d), [(0.0, 1.0)] * 3)
    env.close()
    content = read_recording(env.last_recording_path)
    points = content["/world/source"][0]["Points3D:positions"]
    assert [p[:2] for p in points] == [pytest.approx((10.0, 8.0)), pytest.approx((3.0, 17.0))]
    assert len(content["/world/source/success_radius"][0]["LineStrips3D:strips"]) == 2
    texts = [row["TextLog:text"][0] for row in content["/events"]]
    assert texts[0].startswith("start: 2 sources at (10.00, 8.00) m, 5520 CPM at 1 m, (3.00, 17.00) m")


def test_a_search_for_several_sources_is_recorded_with_its_finds_regions_and_count_posterior(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "eval" / "evaluate.py"
    cli = subprocess.run(
        [sys.executable, str(script), "gradient", "multi_free", "--cases", "50"]
        + ["--record", str(tmp_path / "rrd"), "--out", str(tmp_path / "out"), "--no-progress"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert cli.returncode == 0, cli.stderr
    content = read_recording(tmp_path / "rrd" / "multi_free-050.rrd")
    found = content["/world/estimate/found"]
    assert len(found[0].get("Points3D:positions") or []) == 0 and len(found[-1]["Points3D:positions"]) == 2
    assert [r["Scalars:scalars"][0] for r in content["/estimate/sources_found"]][-1] == 2.0
    p = [r["Scalars:scalars"][0] for r in content["/estimate/p_another_source"]]
    assert all(0.0 <= v <= 1.0 for v in p)
    rings = content["/world/estimate/found/region95"]
    assert len(rings[-1]["LineStrips3D:strips"]) == 2
    # The posterior over the number of sources: the found ones certain, P(another) on one more.
    bars = [r["BarChart:values"][0]["buffer"] for r in content["/estimate/p_count"]]
    assert len(bars) == len(p) and len(bars[-1]) == 4  # K = 0 .. 3 after two finds
    assert sum(bars[-1]) == pytest.approx(1.0) and bars[-1][3] == pytest.approx(p[-1])
    assert content["/events"][-1]["TextLog:text"][0].startswith("all found after")
