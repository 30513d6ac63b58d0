"""saccl.sim.radiation: chords by mj_ray marching vs an analytic slab oracle, the rate law, Poisson readings."""

from __future__ import annotations

import itertools
import math

import mujoco
import numpy as np
import pytest

from saccl.sim.radiation import (
    PAPER_INTENSITY_CPM,
    AnalyticField,
    ChordTracer,
    FieldModel,
    Measurement,
    PointSource,
    box_chord_analytic,
    measure,
    mu_per_m_from_per_cm,
)

OBST = 3  # the obstacle geom group (docs/architecture.md)
TOL_M = 1e-9
BOX = mujoco.mjtGeom.mjGEOM_BOX


# ---------------------------------------------------------------------------------------------- scenes
def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _random_quat(rng: np.random.Generator) -> list[float]:
    q = rng.normal(size=4)
    return list(q / np.linalg.norm(q))


def _scene(seed: int, n_boxes: int = 10, extent: float = 2.0, full_rotations: bool = False):
    """Random group-3 boxes packed densely enough to overlap, plus things the tracer must ignore."""
    rng = np.random.default_rng(seed)
    spec = mujoco.MjSpec()
    wb = spec.worldbody
    for _ in range(n_boxes):
        quat = _random_quat(rng) if full_rotations else _yaw_quat(rng.uniform(0, 2 * math.pi))
        wb.add_geom(
            type=BOX,
            size=rng.uniform(0.05, 0.9, 3),
            pos=rng.uniform(-extent, extent, 3),
            quat=quat,
            group=OBST,
        )
    # A box on a mocap body, which is how world.py holds its obstacle slots.
    mocap = wb.add_body(mocap=True, pos=rng.uniform(-extent, extent, 3), quat=_yaw_quat(0.3))
    mocap.add_geom(type=BOX, size=[0.4, 0.7, 0.5], group=OBST)
    # Distractors in every other group, and an inactive (alpha 0) slot in the obstacle group.
    for group in (0, 1, 2, 4, 5):
        wb.add_geom(type=BOX, size=[0.6, 0.6, 0.6], pos=rng.uniform(-extent, extent, 3), group=group)
        wb.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.7, 0, 0], pos=rng.uniform(-1, 1, 3), group=group
        )
    wb.add_geom(type=BOX, size=[1.0, 1.0, 1.0], pos=[0, 0, 0], rgba=[0, 0, 0, 0], group=OBST)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, data


def _obstacles(model) -> list[int]:
    return [int(g) for g in np.flatnonzero((model.geom_group == OBST) & (model.geom_rgba[:, 3] > 0))]


def _oracle(model, data, p0, p1) -> dict[int, float]:
    out = {}
    for g in _obstacles(model):
        chord = box_chord_analytic(data.geom_xpos[g], model.geom_size[g], data.geom_xmat[g], p0, p1)
        if chord > 0:
            out[g] = chord
    return out


def _inside(model, data, g, rng, shrink=0.999) -> np.ndarray:
    """A uniform random point strictly inside box g."""
    local = rng.uniform(-shrink, shrink, 3) * model.geom_size[g]
    return data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3) @ local


def _assert_match(got: dict[int, float], want: dict[int, float], ctx) -> None:
    for g in set(got) | set(want):
        err = abs(got.get(g, 0.0) - want.get(g, 0.0))
        assert err <= TOL_M, f"geom {g}: tracer {got.get(g, 0.0)!r} vs oracle {want.get(g, 0.0)!r} at {ctx}"
    assert all(v > 0 for v in got.values()), f"zero chords reported: {got}"


# ---------------------------------------------------------------------------------------------- oracle
def test_box_chord_analytic_known_values():
    eye = np.eye(3)
    c, h = [0.0, 0.0, 0.0], [0.5, 0.5, 0.5]
    assert box_chord_analytic(c, h, eye, [-2, 0, 0], [2, 0, 0]) == pytest.approx(1.0, abs=1e-15)
    assert box_chord_analytic(c, h, eye, [0, 0, 0], [2, 0, 0]) == pytest.approx(0.5, abs=1e-15)
    assert box_chord_analytic(c, h, eye, [-0.1, 0, 0], [0.2, 0, 0]) == pytest.approx(0.3, abs=1e-15)
    assert box_chord_analytic(c, h, eye, [-2, 0.6, 0], [2, 0.6, 0]) == 0.0  # parallel, outside the slab
    assert box_chord_analytic(c, h, eye, [1, 1, 1], [2, 2, 2]) == 0.0  # line passes but segment misses
    assert box_chord_analytic(c, h, eye, [-1, -1, -1], [1, 1, 1]) == pytest.approx(math.sqrt(3), abs=1e-15)
    # A square box turned 45 degrees about z: the x axis runs along its diagonal.
    r = np.array(
        [
            [math.cos(0.25 * math.pi), -math.sin(0.25 * math.pi), 0],
            [math.sin(0.25 * math.pi), math.cos(0.25 * math.pi), 0],
            [0, 0, 1],
        ]
    )
    assert box_chord_analytic([3, 0, 0], h, r.ravel(), [0, 0, 0], [6, 0, 0]) == pytest.approx(
        math.sqrt(2), abs=1e-12
    )


def test_box_chord_analytic_matches_dense_sampling():
    # An independent check of the oracle itself: the fraction of sample points inside the box.
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _random_quat(rng)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array(q))
        rot = rot.reshape(3, 3)
        c, h = rng.uniform(-1, 1, 3), rng.uniform(0.2, 1.0, 3)
        p0, p1 = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
        t = (np.arange(200_000) + 0.5) / 200_000
        pts = p0 + t[:, None] * (p1 - p0)
        local = (pts - c) @ rot  # rows: R^T (p - c)
        frac = np.mean(np.all(np.abs(local) <= h, axis=1))
        want = frac * np.linalg.norm(p1 - p0)
        assert box_chord_analytic(c, h, rot, p0, p1) == pytest.approx(want, abs=1e-4)


# ---------------------------------------------------------------------------------------------- tracer
@pytest.mark.parametrize("seed,full_rotations", [(0, False), (1, False), (2, True)])
def test_tracer_matches_oracle_random_segments(seed, full_rotations):
    model, data = _scene(seed, full_rotations=full_rotations)
    tracer = ChordTracer(model, OBST)
    boxes = _obstacles(model)
    rng = np.random.default_rng(100 + seed)
    n_crossed = 0
    for i in range(1500):
        kind = i % 5
        p0, p1 = rng.uniform(-3.5, 3.5, 3), rng.uniform(-3.5, 3.5, 3)
        if kind == 1:  # start inside a box
            p0 = _inside(model, data, rng.choice(boxes), rng)
        elif kind == 2:  # end inside a box
            p1 = _inside(model, data, rng.choice(boxes), rng)
        elif kind == 3:  # both inside, different boxes
            p0, p1 = (_inside(model, data, g, rng) for g in rng.choice(boxes, 2, replace=False))
        elif kind == 4:  # both inside the same box
            g = rng.choice(boxes)
            p0, p1 = _inside(model, data, g, rng), _inside(model, data, g, rng)
        want = _oracle(model, data, p0, p1)
        n_crossed += len(want)
        _assert_match(tracer.chords(data, p0, p1), want, (seed, i, p0, p1))
    assert n_crossed > 1500  # the scenes are dense enough to exercise the marching


def test_tracer_endpoints_in_overlaps():
    # Endpoints inside two or more overlapping boxes at once.
    model, data = _scene(3, n_boxes=12, extent=1.0)
    tracer = ChordTracer(model, OBST)
    boxes = _obstacles(model)
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(4000):
        p0 = _inside(model, data, rng.choice(boxes), rng)
        depth = sum(
            box_chord_analytic(data.geom_xpos[g], model.geom_size[g], data.geom_xmat[g], p0, p0 + 1e-6) > 0
            for g in boxes
        )
        if depth < 2:
            continue
        found += 1
        for p1 in (rng.uniform(-3, 3, 3), _inside(model, data, rng.choice(boxes), rng)):
            _assert_match(tracer.chords(data, p0, p1), _oracle(model, data, p0, p1), (p0, p1))
            _assert_match(tracer.chords(data, p1, p0), _oracle(model, data, p1, p0), (p1, p0))
    assert found > 200


@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_tracer_flush_boxes_sharing_faces(order):
    # Boxes side by side with exactly coincident faces, in every geom-id order: the hits tie at the
    # shared faces. (A nudge-past-each-hit march loses the middle box here for 2 of the 6 orders.)
    spec = mujoco.MjSpec()
    centers = [0.5, 1.5, 2.5]
    for k in order:
        spec.worldbody.add_geom(type=BOX, size=[0.5, 0.5, 0.5], pos=[centers[k], 0, 0], group=OBST)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    tracer = ChordTracer(model, OBST)
    rng = np.random.default_rng(11)
    segments = [([-1, 0.1, 0.2], [4, 0.1, 0.2]), ([0.5, 0, 0], [4, 0, 0]), ([0.5, 0, 0], [2.5, 0.1, 0])]
    segments += [([1.0, 0.1, 0.0], [2.0, 0.1, 0.0]), ([-1.0, 0.5, 0.5], [4.0, 0.5, 0.5])]  # on faces/edges
    lo, hi = [-1, -0.45, -0.45], [4, 0.45, 0.45]
    segments += [(rng.uniform(lo, hi), rng.uniform(lo, hi)) for _ in range(300)]
    for p0, p1 in segments:
        for a, b in ((p0, p1), (p1, p0)):
            _assert_match(tracer.chords(data, a, b), _oracle(model, data, a, b), (order, a, b))


def test_tracer_restores_geom_groups(monkeypatch):
    # The tracer hides hit geoms by moving them to another group during a call; it must put them back.
    model, data = _scene(5)
    before = model.geom_group.copy()
    tracer = ChordTracer(model, OBST)
    rng = np.random.default_rng(8)
    for _ in range(50):
        tracer.chords(data, rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3))
    np.testing.assert_array_equal(model.geom_group, before)

    def boom(*args):
        raise KeyError("boom")

    monkeypatch.setattr(tracer, "_exit", boom)
    with pytest.raises(KeyError):
        for _ in range(50):
            tracer.chords(data, rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3))
    np.testing.assert_array_equal(model.geom_group, before)


def test_tracer_follows_moved_mocap_obstacle():
    model, data = _scene(4)
    tracer = ChordTracer(model, OBST)
    mocap_geom = int(np.flatnonzero(model.body_mocapid[model.geom_bodyid] >= 0)[0])
    rng = np.random.default_rng(5)
    for _ in range(20):
        data.mocap_pos[0] = rng.uniform(-2, 2, 3)
        mujoco.mj_kinematics(model, data)
        p0 = _inside(model, data, mocap_geom, rng)
        p1 = rng.uniform(-3, 3, 3)
        _assert_match(tracer.chords(data, p0, p1), _oracle(model, data, p0, p1), (p0, p1))


def test_tracer_degenerate_segments_and_empty_group():
    model, data = _scene(0)
    tracer = ChordTracer(model, OBST)
    g = _obstacles(model)[0]
    p = data.geom_xpos[g].copy()
    assert tracer.chords(data, p, p) == {}  # zero length (mj_ray would abort the process on it)
    assert tracer.chords(data, p, p + [1e-12, 0, 0]) == {}
    # A tracer for group 4 sees only that group's distractors (a box and a sphere in _scene).
    box4 = int(np.flatnonzero((model.geom_group == 4) & (model.geom_type == BOX))[0])
    c = data.geom_xpos[box4]
    got = ChordTracer(model, 4).chords(data, c - [5, 0, 0], c + [5, 0, 0])
    assert got[box4] == pytest.approx(1.2, abs=TOL_M)  # axis-aligned, half size 0.6
    assert all(model.geom_group[g] == 4 for g in got)
    assert ChordTracer(model, OBST).chords(data, [40, 40, 40], [50, 40, 40]) == {}  # nothing out there


def test_tracer_optical_depth():
    model, data = _scene(1)
    tracer = ChordTracer(model, OBST)
    rng = np.random.default_rng(2)
    mu = np.zeros(model.ngeom)
    mu[_obstacles(model)] = rng.uniform(0, 30, len(_obstacles(model)))
    for _ in range(200):
        p0, p1 = rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        want = sum(mu[g] * chord for g, chord in _oracle(model, data, p0, p1).items())
        assert tracer.optical_depth(data, p0, p1, mu) == pytest.approx(want, abs=1e-8)
    # inf mu: inf depth when crossed, untouched when not crossed (no 0 * inf NaN)
    g = _obstacles(model)[0]
    mu_inf = np.zeros(model.ngeom)
    mu_inf[g] = np.inf
    c = data.geom_xpos[g]
    assert tracer.optical_depth(data, c - [5, 0, 0], c + [5, 0, 0], mu_inf) == math.inf
    far = np.array([50.0, 50.0, 50.0])
    assert tracer.optical_depth(data, far, far + 1, mu_inf) == 0.0
    mu_nan = mu.copy()
    mu_nan[g] = np.nan
    with pytest.raises(ValueError, match="attenuation"):
        tracer.optical_depth(data, c - [5, 0, 0], c + [5, 0, 0], mu_nan)


def test_tracer_errors():
    model, data = _scene(0)
    with pytest.raises(ValueError, match="geom_group"):
        ChordTracer(model, 6)
    with pytest.raises(RuntimeError, match="mj_kinematics"):
        ChordTracer(model, OBST).chords(mujoco.MjData(model), [0, 0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="start_m"):
        ChordTracer(model, OBST).chords(data, [0, np.nan, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="end_m"):
        ChordTracer(model, OBST).chords(data, [0, 0, 0], [1, 1])
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1], group=OBST)
    with pytest.raises(ValueError, match="convex primitives"):
        ChordTracer(spec.compile(), OBST)


# ---------------------------------------------------------------------------------------------- field
def _free_field(bg=20.0, **kw) -> AnalyticField:
    return AnalyticField([PointSource((1.0, 2.0, 0.5), 5520.0)], bg, **kw)


def test_mu_conversion_and_defaults():
    assert mu_per_m_from_per_cm(0.1) == pytest.approx(10.0)
    s = PointSource([0, 0, 0])
    assert s.intensity_cpm == PAPER_INTENSITY_CPM == 5520.0 and s.r0_m == 1.0
    assert isinstance(s.position_m, tuple)
    assert isinstance(_free_field(), FieldModel)


def test_inverse_square_law():
    bg = 20.0
    f = _free_field(bg)
    src = np.array(f.sources[0].position_m)
    rng = np.random.default_rng(3)
    for _ in range(50):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        r = rng.uniform(0.2, 30.0)
        near, far = f.expected_cpm(src + r * u), f.expected_cpm(src + 2 * r * u)
        assert (near - bg) / (far - bg) == pytest.approx(4.0, rel=1e-12)
        assert near - bg == pytest.approx(5520.0 / r**2, rel=1e-12)
    assert f.expected_cpm(src + [1.0, 0, 0]) == pytest.approx(5520.0 + bg, rel=1e-12)  # I at r0


def test_r_min_clamp():
    bg = 20.0
    f = _free_field(bg, r_min_m=0.1)
    src = np.array(f.sources[0].position_m)
    cap = 5520.0 * (1.0 / 0.1) ** 2 + bg
    assert f.expected_cpm(src) == pytest.approx(cap, rel=1e-12)
    assert f.expected_cpm(src + [0.05, 0, 0]) == pytest.approx(cap, rel=1e-12)
    assert f.expected_cpm(src + [0.2, 0, 0]) == pytest.approx(5520.0 / 0.04 + bg, rel=1e-12)


def _slab_scene():
    """One axis-aligned box from x = 1.5 to 2.5 (chord 1 m along the x axis), plus a random-yaw box."""
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=BOX, size=[0.5, 0.5, 0.5], pos=[2.0, 0, 0], group=OBST)
    spec.worldbody.add_geom(type=BOX, size=[0.3, 0.8, 0.5], pos=[-3.0, 0, 0], quat=_yaw_quat(0.7), group=OBST)
    spec.worldbody.add_geom(type=BOX, size=[0.5, 0.5, 0.5], pos=[0, 3.0, 0], group=1)  # distractor
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, data


def test_exponential_attenuation():
    model, data = _slab_scene()
    bg = 20.0
    src = PointSource((0.0, 0.0, 0.0), 5520.0)
    mu = np.zeros(model.ngeom)
    field = AnalyticField([src], bg, ChordTracer(model, OBST), data, mu)
    free = AnalyticField([src], bg)
    rng = np.random.default_rng(4)
    for mu_box in (0.0, 1.0, 10.0, mu_per_m_from_per_cm(0.1), 55.5):
        mu[:] = mu_box  # in place: the field sees it
        p = np.array([4.0, 0.0, 0.0])
        assert (field.expected_cpm(p) - bg) / (free.expected_cpm(p) - bg) == pytest.approx(
            math.exp(-mu_box * 1.0), rel=1e-12
        )
        for _ in range(20):  # the rotated box, any chord
            p = np.array([-5.0, *rng.uniform(-0.8, 0.8, 2)])
            chord = box_chord_analytic(
                data.geom_xpos[1], model.geom_size[1], data.geom_xmat[1], src.position_m, p
            )
            ratio = (field.expected_cpm(p) - bg) / (free.expected_cpm(p) - bg)
            assert ratio == pytest.approx(math.exp(-mu_box * chord), rel=1e-9)
    # the distractor in group 1 never attenuates
    mu[:] = 100.0
    assert field.expected_cpm([0, 5, 0]) == pytest.approx(free.expected_cpm([0, 5, 0]), rel=1e-15)
    # chords() per source, for inspection
    (ch,) = field.chords([4.0, 0, 0])
    assert ch == {0: pytest.approx(1.0, abs=1e-12)}


def test_infinite_mu_leaves_only_background():
    model, data = _slab_scene()
    mu = np.zeros(model.ngeom)
    mu[0] = np.inf
    field = AnalyticField([PointSource((0, 0, 0))], 20.0, ChordTracer(model, OBST), data, mu)
    assert field.expected_cpm([4.0, 0, 0]) == 20.0
    assert field.expected_cpm([2.0, 0, 0]) == 20.0  # detector inside the opaque box
    open_side = field.expected_cpm([-0.0, 4.0, 0])  # the opaque box is not on this line
    assert math.isfinite(open_side) and open_side == pytest.approx(5520.0 / 16 + 20.0, rel=1e-12)
    # a source inside an opaque box is invisible everywhere
    inside = AnalyticField([PointSource((2.0, 0.1, 0))], 20.0, ChordTracer(model, OBST), data, mu)
    grid = inside.expected_cpm_grid(np.linspace(-5, 5, 7), np.linspace(-5, 5, 5), 0.0)
    assert np.all(grid == 20.0)


def test_multiple_sources_add_and_grid():
    model, data = _slab_scene()
    mu = np.full(model.ngeom, 10.0)
    tracer = ChordTracer(model, OBST)
    sources = [PointSource((0, 0, 0), 5520.0), PointSource((5.0, 1.0, 0.0), 1000.0, r0_m=2.0)]
    both = AnalyticField(sources, 20.0, tracer, data, mu)
    singles = [AnalyticField([s], 20.0, tracer, data, mu) for s in sources]
    rng = np.random.default_rng(6)
    for _ in range(50):
        p = rng.uniform(-6, 6, 3)
        assert both.expected_cpm(p) == pytest.approx(
            sum(f.expected_cpm(p) for f in singles) - 20.0, rel=1e-12
        )
    xs, ys = np.linspace(-4, 6, 6), np.linspace(-2, 2, 3)
    grid = both.expected_cpm_grid(xs, ys, 0.25)
    assert grid.shape == (3, 6)
    assert grid[2, 4] == pytest.approx(both.expected_cpm((xs[4], ys[2], 0.25)), rel=1e-15)
    assert len(both.chords([4.0, 0.0, 0.0])) == 2


def test_field_errors():
    model, data = _slab_scene()
    tracer = ChordTracer(model, OBST)
    good_mu = np.zeros(model.ngeom)
    src = [PointSource((0, 0, 0))]
    with pytest.raises(ValueError, match="background_cpm"):
        AnalyticField(src, -1.0)
    with pytest.raises(ValueError, match="r_min_m"):
        AnalyticField(src, 0.0, r_min_m=0.0)
    with pytest.raises(ValueError, match="mu_per_m_by_geom"):
        AnalyticField(src, 0.0, tracer, data, np.zeros(model.ngeom + 1))
    with pytest.raises(ValueError, match="mu_per_m_by_geom"):
        AnalyticField(src, 0.0, tracer, data, np.full(model.ngeom, -1.0))
    with pytest.raises(ValueError, match="needs data"):
        AnalyticField(src, 0.0, tracer, None, good_mu)
    with pytest.raises(TypeError):
        AnalyticField([(0, 0, 0)], 0.0)
    with pytest.raises(ValueError, match="point_m"):
        AnalyticField(src, 0.0).expected_cpm([0, 0, math.inf])
    with pytest.raises(ValueError, match="intensity_cpm"):
        PointSource((0, 0, 0), -5.0)
    with pytest.raises(ValueError, match="r0_m"):
        PointSource((0, 0, 0), 5.0, 0.0)
    with pytest.raises(ValueError, match="position_m"):
        PointSource((0, 0))
    with pytest.raises(ValueError, match="position_m"):
        PointSource((0, 0, math.nan))


# ---------------------------------------------------------------------------------------------- readings
@pytest.mark.parametrize("rate_cpm,dwell_s", [(5520.0, 1.0), (120.0, 0.5), (20.0, 3.0)])
def test_poisson_mean_and_variance(rate_cpm, dwell_s):
    rng = np.random.default_rng(12345)
    n = 40_000
    readings = [measure(rate_cpm, dwell_s, rng) for _ in range(n)]
    counts = np.array([r.counts for r in readings], dtype=float)
    lam = rate_cpm * dwell_s / 60.0
    # 8-sigma bounds: no flake, but a factor-60 slip (or cpm reported as counts) is far outside.
    mean_sd = math.sqrt(lam / n)
    var_sd = math.sqrt((lam + 2 * lam**2) / n)
    assert abs(counts.mean() - lam) < 8 * mean_sd + 1e-12
    assert abs(counts.var(ddof=1) - lam) < 8 * var_sd + 1e-12
    for r in readings[:2000]:
        assert isinstance(r.counts, int)
        assert r.cpm == r.counts * 60.0 / dwell_s
        assert r.dwell_s == dwell_s
    cpm = np.array([r.cpm for r in readings])
    assert abs(cpm.mean() - rate_cpm) < 8 * mean_sd * 60.0 / dwell_s


def test_measure_reproducible_and_zero_rate():
    a = [measure(300.0, 1.0, np.random.default_rng(9)).counts for _ in range(3)]
    assert a[0] == a[1] == a[2]
    assert measure(0.0, 2.0, np.random.default_rng(0)) == Measurement(counts=0, cpm=0.0, dwell_s=2.0)


@pytest.mark.parametrize(
    "rate,dwell,match",
    [
        (-1.0, 1.0, "expected_cpm"),
        (math.nan, 1.0, "expected_cpm"),
        (math.inf, 1.0, "expected_cpm"),
        (10.0, 0.0, "dwell_s"),
        (10.0, -1.0, "dwell_s"),
        (10.0, math.nan, "dwell_s"),
    ],
)
def test_measure_rejects_bad_input(rate, dwell, match):
    with pytest.raises(ValueError, match=match):
        measure(rate, dwell, np.random.default_rng(0))


def test_measure_rejects_non_generator():
    with pytest.raises(TypeError, match="Generator"):
        measure(10.0, 1.0, np.random.RandomState(0))
