"""The hybrid APF + ST-Transformer and the standalone ST-Transformer planner.

Small terrains and the untrained model (deterministic), so these stay fast; the guarantees
tested (the shield, reaching reachable goals, closed-loop stepping) do not depend on training.
"""
from __future__ import annotations

import numpy as np
import pytest

from auv_planner_ros.core.errors import ParameterError
from auv_planner_ros.core.geometry import segment_is_free
from auv_planner_ros.core.metrics import evaluate_path
from auv_planner_ros.core.planners import make_planner, StepStatus
from auv_planner_ros.core.planners.grid_search import grid_path
from auv_planner_ros.core.planners.hybrid import HybridConfig, HybridStepper, shield_step
from auv_planner_ros.core.terrain import Terrain


def random_terrain(rng: np.random.Generator, size: int = 48) -> Terrain:
    """Random blobs and bars: many narrow gaps and concave pockets."""
    z = np.zeros((size, size))
    yy, xx = np.mgrid[:size, :size]
    for _ in range(rng.integers(8, 16)):
        cx, cy = rng.uniform(0, size, 2)
        r = rng.uniform(2.0, 7.0)
        z[(xx - cx) ** 2 + (yy - cy) ** 2 < r * r] = 1.0
    for _ in range(rng.integers(1, 4)):
        r0, c0 = rng.integers(0, size, 2)
        if rng.random() < 0.5:
            z[r0, c0:c0 + rng.integers(5, 20)] = 1.0
        else:
            z[r0:r0 + rng.integers(5, 20), c0] = 1.0
    return Terrain(z, tau=0.5)


def safe_pair(rng: np.random.Generator, terrain: Terrain) -> tuple[tuple, tuple]:
    safe = np.argwhere(~terrain.unsafe)
    while True:
        a, b = safe[rng.integers(len(safe), size=2)]
        if np.hypot(*(a - b)) > terrain.width / 3:
            return (float(a[1]), float(a[0])), (float(b[1]), float(b[0]))


def u_trap() -> tuple[Terrain, tuple, tuple]:
    """A U-shaped wall open away from the goal, with the start inside it."""
    z = np.zeros((60, 60))
    z[15:45, 35] = 1.0   # the bottom of the U, between start and goal
    z[15, 15:36] = 1.0   # the two arms, opening toward -x
    z[44, 15:36] = 1.0
    return Terrain(z, tau=0.5), (28.0, 30.0), (52.0, 30.0)


def test_weights_must_put_safety_first():
    with pytest.raises(ParameterError, match='w1 > w2 > w3'):
        make_planner('hybrid_apf_st', untrained=True, w1=0.3, w2=0.5, w3=0.1)
    with pytest.raises(ParameterError):
        make_planner('hybrid_apf_st', untrained=True, w1=0.6, w2=0.1, w3=0.1)
    make_planner('hybrid_apf_st', untrained=True, w1=0.5, w2=0.4, w3=0.1)


def test_w2_zero_is_the_ablation_without_the_model():
    # The ordering applies to the terms in use: w2 = 0 switches the learned term off.
    t, s, g = u_trap()
    r = make_planner('hybrid_apf_st', w2=0.0).plan(t, s, g)
    assert r.success and r.info['inferences'] == 0
    assert evaluate_path(t, r.path, g, start=s).collision_rate == 0.0
    with pytest.raises(ParameterError):
        make_planner('hybrid_apf_st', w1=0.1, w2=0.0, w3=0.2)  # w1 > w3 still holds


def test_shield_step_picks_the_closest_free_heading():
    blocked = np.zeros((20, 20), dtype=np.uint8)
    blocked[:, 12] = 1                                   # a wall straight ahead (+x)
    dx, dy, ok = shield_step(blocked, 10.0, 10.0, 2.0, 0.3, np.radians(10.0), 1.0)
    assert ok and segment_is_free(blocked, 10.0, 10.0, 10.0 + dx, 10.0 + dy)
    assert dx < 2.0 and np.hypot(dx, dy) > 0.99       # turned, not stopped
    free = np.zeros((20, 20), dtype=np.uint8)
    assert shield_step(free, 10.0, 10.0, 2.0, 0.3, 0.2, 1.0) == (2.0, 0.3, True)


@pytest.mark.parametrize('nav_cells', [256, 16])
def test_shield_never_enters_or_crosses_unsafe_cells(nav_cells):
    """Property test: random terrains, random endpoints, every step of every episode.

    ``nav_cells=16`` coarsens the navigation field (3 x 3 blocks on these 48 x 48 maps), so
    the coarse guide, the local fields and the stall fallback are exercised too.
    """
    rng = np.random.default_rng(7)
    planner = make_planner('hybrid_apf_st', untrained=True, max_steps=1500,
                           nav_cells=nav_cells)
    episodes = reached = 0
    for _ in range(16):
        terrain = random_terrain(rng)
        blocked = terrain.unsafe_u8
        for _ in range(2):
            start, goal = safe_pair(rng, terrain)
            res = planner.plan(terrain, start, goal, seed=episodes)
            path = res.path
            episodes += 1
            for a, b in zip(path[:-1], path[1:]):
                assert segment_is_free(blocked, a[0], a[1], b[0], b[1]), (start, goal, a, b)
            assert evaluate_path(terrain, path, goal).collision_rate == 0.0
            if grid_path(terrain, start, goal).path is not None:
                # Reachable goals are reached, exactly.
                assert res.success, (start, goal, res.info)
                assert np.array_equal(path[-1], goal)
                reached += 1
            else:
                assert not res.success
    assert reached >= episodes // 2


def test_hybrid_escapes_a_u_shaped_trap():
    terrain, start, goal = u_trap()
    res = make_planner('hybrid_apf_st', untrained=True).plan(terrain, start, goal)
    m = evaluate_path(terrain, res.path, goal)
    assert res.success and m.collision_rate == 0.0
    # It leaves the U around an arm instead of pushing against its bottom for long.
    assert m.length < 3.0 * grid_path(terrain, start, goal).cost


def test_closed_loop_with_supplied_positions():
    """A node feeds back measured poses: slightly off the commanded ones, never unsafe."""
    terrain, start, goal = u_trap()
    rng = np.random.default_rng(3)
    stepper = HybridStepper(HybridConfig(untrained=True))
    stepper.reset(terrain, start, goal)
    pose = np.array(start)
    for _ in range(2000):
        out = stepper.step(position=pose)
        if out.status is not StepStatus.RUNNING:
            break
        assert terrain.is_safe_point(out.position)
        assert segment_is_free(terrain.unsafe_u8, pose[0], pose[1], *out.position)
        noisy = out.position + rng.normal(0.0, 0.1, 2)
        pose = noisy if terrain.is_safe_point(noisy) else out.position
    assert out.status is StepStatus.REACHED
    np.testing.assert_array_equal(out.position, goal)
    # Exact feedback of the stepper's own outputs reproduces the rollout.
    stepper.reset(terrain, start, goal)
    fed = [np.array(start)]
    while stepper.status is StepStatus.RUNNING:
        fed.append(stepper.step(position=fed[-1], velocity=stepper.velocity).position)
    res = make_planner('hybrid_apf_st', untrained=True).plan(terrain, start, goal)
    np.testing.assert_allclose(np.array(fed), res.path)


def test_supplied_position_inside_unsafe_terrain_is_led_out():
    terrain, start, goal = u_trap()
    stepper = HybridStepper(HybridConfig(untrained=True))
    stepper.reset(terrain, start, goal)
    out = stepper.step(position=(35.0, 30.0))             # on the wall
    assert terrain.is_safe_point(out.position)
    assert stepper.stats()['recoveries'] == 1


def test_unreachable_goal_fails_quickly():
    z = np.zeros((30, 30))
    z[:, 15] = 1.0
    res = make_planner('hybrid_apf_st', untrained=True).plan(Terrain(z, tau=0.5), (5, 5),
                                                             (25, 25))
    assert not res.success and res.info['steps'] <= 2 and res.reason


def test_untrained_is_deterministic_and_the_paper_mode_runs():
    terrain, start, goal = u_trap()
    for params in ({}, {'shield': False, 'max_steps': 300}):
        a = make_planner('hybrid_apf_st', untrained=True, **params).plan(terrain, start, goal,
                                                                         seed=1)
        b = make_planner('hybrid_apf_st', untrained=True, **params).plan(terrain, start, goal,
                                                                         seed=1)
        np.testing.assert_array_equal(a.path, b.path)
        assert a.info == b.info
    st1 = make_planner('st_transformer', untrained=True, max_steps=300).plan(terrain, start, goal)
    st2 = make_planner('st_transformer', untrained=True, max_steps=300).plan(terrain, start, goal)
    np.testing.assert_array_equal(st1.path, st2.path)
    assert 'fallbacks' in st1.info


def test_st_transformer_falls_back_to_the_goal_direction():
    """An untrained model's unusable predictions are replaced by the goal direction."""
    terrain = Terrain(np.zeros((40, 40)), tau=0.5)
    res = make_planner('st_transformer', untrained=True, backward_cos=0.99).plan(
        terrain, (2.0, 20.0), (37.0, 20.0))
    assert res.success and res.info['fallbacks'] > 0
    np.testing.assert_array_equal(res.path[-1], (37.0, 20.0))
    assert res.info['fallbacks'] <= res.info['steps']


@pytest.mark.parametrize('params', [{}, {'model_every': 3}, {'untrained': True}])
def test_st_transformer_compiled_rollout_is_the_stepper_stepped(params):
    """plan() runs the step kernel in a compiled loop; stepping the same stepper from Python
    (the node's way) gives the same path, fallbacks and inferences, exactly."""
    from auv_planner_ros.core.planners.base import rollout
    from auv_planner_ros.core.seabed import generate_seabed

    terrain = generate_seabed(160, 4)
    planner = make_planner('st_transformer', **params)
    start, goal = np.array([10.0, 12.0]), np.array([150.0, 140.0])
    res = planner.plan(terrain, start, goal)
    path, ok, info = rollout(planner.make_stepper(), terrain, start, goal, seed=0,
                             max_steps=planner.config.max_steps)
    np.testing.assert_array_equal(res.path, path)
    assert res.success == ok and res.info['steps'] == info['steps'] > 10
    for key in ('fallbacks', 'inferences', 'model_steps'):
        assert res.info[key] == info[key]
    if params.get('model_every'):
        assert info['inferences'] < info['model_steps']


def test_st_transformer_steps_from_a_supplied_pose():
    terrain = Terrain(np.zeros((40, 40)), tau=0.5)
    st = make_planner('st_transformer', untrained=True).make_stepper()
    st.reset(terrain, (2.0, 20.0), (37.0, 20.0))
    out = st.step(position=(10.0, 20.0))
    assert out.status is StepStatus.RUNNING
    np.testing.assert_allclose(np.hypot(*(out.position - (10.0, 20.0))), 2.0)
    np.testing.assert_allclose(out.velocity, out.position - (10.0, 20.0))
    assert set(out.forces) == {'d_learned', 'd_goal', 'direction'}
    np.testing.assert_allclose(out.forces['d_goal'], [1.0, 0.0])
    for _ in range(20):
        out = st.step()
    assert out.status is StepStatus.REACHED and st.status is StepStatus.REACHED
    assert np.hypot(*(out.position - (37.0, 20.0))) <= st.config.goal_reach
    assert st.step().status is StepStatus.REACHED  # no motion once there


def test_prepare_computes_the_full_field_ahead_and_changes_no_step():
    """The node's episode worker resets through SteppedReference, which runs the stepper's
    prepare(): the full-resolution field is computed then, not in a control tick, and the path
    is the one plan() gives."""
    import math

    from auv_planner_ros.core.follower import SteppedReference
    from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
    from auv_planner_ros.core.seabed import generate_seabed

    terrain = generate_seabed(192, 3)
    s = scaled_scenario(SCENARIOS['medium'], terrain.shape)
    planner = make_planner('hybrid_apf_st', nav_cells=32)
    ref = planner.plan(terrain, s.start, s.goal)
    assert ref.success and ref.info['fine_field']  # this episode needs the full field
    follow = SteppedReference(planner.make_stepper(), max_steps=planner.config.max_steps)
    follow.reset(terrain, s.start, s.goal)
    nav = follow.stepper.law.nav
    assert nav.fine_computations == 1 and not nav.using_fine  # ready, not yet in use
    follow.advance(progress=0.0, trail_length=0.0, lead=math.inf, max_steps=10 ** 6,
                   time_budget=math.inf)
    assert follow.status is StepStatus.REACHED
    assert nav.using_fine and nav.fine_computations == 1
    np.testing.assert_array_equal(follow.points, ref.path)


@pytest.mark.parametrize('role', ['blend', 'residual'])
def test_the_planner_reads_the_shipped_model_of_its_role(role):
    """``weights=''`` is the shipped model of the role, in the planner as in a bare stepper:
    the residual role's is the hybrid's own (it reads the carrot), so a plan of the planner
    is the stepper's rollout, step for step."""
    from auv_planner_ros.core.planners.base import rollout

    t, s, g = u_trap()
    opts = {'learned_role': role, 'w2': 0.3, 'model_every': 1, 'backward_cos': -1.0}
    planner = make_planner('hybrid_apf_st', **opts)
    stepper = HybridStepper(HybridConfig(**opts))
    from auv_planner_ros.core.learning.weights import HYBRID_WEIGHTS, load_members
    # the hybrid's own model reads the carrot (and, this file, the route beyond it)
    context = load_members(HYBRID_WEIGHTS)[0].context if role == 'residual' else 'start'
    assert (context != 'start') == (role == 'residual')
    assert planner.make_stepper().predictor.cfg.context == context
    assert stepper.predictor.cfg.context == context
    path = rollout(stepper, t, s, g, seed=0, max_steps=2000)[0]
    np.testing.assert_array_equal(planner.plan(t, s, g, seed=0).path, path)


@pytest.mark.parametrize('nav_cells', [256, 16])
def test_route_point_follows_the_field_to_the_goal(nav_cells):
    """The route beyond a point (what a carrot+route model reads): lower on the cost-to-go,
    and the goal itself once the descent gets there; on the full field and the coarse one."""
    from auv_planner_ros.core.planners.navigation_field import NavigationField

    t, s, g = u_trap()
    start, goal = np.array(s), np.array(g)
    nav = NavigationField(t, start, goal, nav_cells=nav_cells, block_fraction=0.5)
    assert (nav.factor == 1) == (nav_cells == 256)
    q = nav.route_point(start, 16.0)
    assert t.is_safe_point(q) and nav.value(q) < nav.value(start)
    np.testing.assert_array_equal(nav.route_point(start, 1e4), goal)


def test_trained_hybrid_on_a_procedural_seabed():
    """The shipped model, the coarse navigation field (nav_cells 64 on a 192 grid) and the
    five scaled scenarios: every one reached, exactly, without a collision."""
    from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
    from auv_planner_ros.core.seabed import generate_seabed

    terrain = generate_seabed(192, 3)
    planner = make_planner('hybrid_apf_st', nav_cells=64)
    for sc in SCENARIOS.values():
        s = scaled_scenario(sc, terrain.shape)
        res = planner.plan(terrain, s.start, s.goal)
        m = evaluate_path(terrain, res.path, s.goal, start=s.start)
        assert res.success and m.success, (sc.name, res.info)
        assert m.collision_rate == 0.0
        np.testing.assert_array_equal(res.path[-1], s.goal)
        assert m.length < 1.5 * grid_path(terrain, s.start, s.goal).cost


def test_turn_bound_keeps_the_heading_change_of_a_step_within_it():
    """max_turn_step: with the goal behind the vehicle on open ground, the step turns by at
    most the bound (0 = unbounded turns straight round)."""
    import math

    t = Terrain.from_occupancy(np.zeros((80, 80), dtype=bool))
    for bound in (0.45, 0.0):
        st = HybridStepper(HybridConfig(w2=0.0, max_turn_step=bound))
        st.reset(t, (60.0, 40.0), (10.0, 40.0))
        out = st.step(position=(60.0, 40.0), velocity=(2.0, 0.0))  # heading +x, goal at -x
        turn = abs(math.atan2(out.velocity[1], out.velocity[0]))
        if bound:
            assert turn <= bound and st.stats()['turn_limited'] == 1
        else:
            assert turn > 2.5


@pytest.mark.parametrize('width', [1, 2])
def test_close_gaps_closes_only_what_is_too_narrow(width):
    """A gap of up to 2 x width cells between two unsafe walls closes, a wider one stays open;
    nothing unsafe is opened and the array's edge closes nothing."""
    from auv_planner_ros.core.planners.navigation_field import close_gaps

    for gap in range(1, 7):
        u = np.zeros((12, 24), dtype=bool)
        u[2:10, :6] = True
        u[2:10, 6 + gap:] = True
        closed = close_gaps(u, width)
        assert closed[u].all()
        assert closed[6, 6:6 + gap].all() == (gap <= 2 * width), gap
        assert not closed[0].any() and not closed[-1].any()  # open water along the edge


def test_guide_points_keep_out_of_one_cell_slots():
    """A coarse cell whose centre lies in a one-cell slot gets a guide point with room
    around it (nav_gap_close > 0), not the slot cell nearest its centre."""
    from auv_planner_ros.core.planners.navigation_field import NavigationField

    z = np.zeros((64, 64))
    z[17:23, 17:19] = 1.0  # two walls around the slot column 19, at the centre of the
    z[17:23, 20:22] = 1.0  # coarse cell of rows and columns 16-23
    t = Terrain(z, tau=0.5)
    start, goal = np.array([2.0, 2.0]), np.array([60.0, 60.0])
    guides = {}
    for width in (0, 1):
        nav = NavigationField(t, start, goal, nav_cells=8, block_fraction=0.9,
                              gap_width=width)
        guides[width] = nav.guide[2, 2]
    assert tuple(guides[0]) == (19.0, 19.0)  # the slot
    x, y = guides[1].astype(int)
    assert not t.unsafe[y - 1:y + 2, x - 1:x + 2].any()


def test_no_about_turn_into_a_dead_end_gap_on_the_default_seabed():
    """The default seabed's medium scenario: the coarse guide point of the cell next to the
    start lies in a one-cell dead-end slot; following it meant a 3.0 rad about-turn. Keeping
    the guidance out of gaps too narrow to turn in leaves no turn above 1 rad."""
    from auv_planner_ros.core.scenarios import SCENARIOS
    from auv_planner_ros.core.seabed import generate_seabed

    terrain = generate_seabed(992, 0)
    s = SCENARIOS['medium']
    turns = {}
    for width in (0, 2):
        res = make_planner('hybrid_apf_st', w2=0.0, nav_gap_close=width).plan(
            terrain, s.start, s.goal)
        m = evaluate_path(terrain, res.path, s.goal, start=s.start)
        assert res.success and m.collision_rate == 0.0
        turns[width] = m.max_turn
    assert turns[0] > 3.0 and turns[2] < 1.0, turns


def test_preview_is_the_laws_own_future_and_changes_nothing():
    """``HybridStepper.preview``: with the stepper's own options, exactly the steps it then
    takes; with the learned term off, the ``w2=0`` law's steps from the same state; and the
    previewed stepper's own path is the same as without any preview."""
    from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
    from auv_planner_ros.core.seabed import generate_seabed
    terrain = generate_seabed(160, 5)
    sc = scaled_scenario(SCENARIOS['diagonal'], terrain.shape)
    start, goal = np.array(sc.start, float), np.array(sc.goal, float)

    def run(cfg, *, previews=()):
        s = HybridStepper(cfg)
        s.reset(terrain, start, goal, seed=0)
        path, seen = [s.position], {}
        for k in range(120):
            if k in previews:
                seen[k] = (s.preview(15), s.preview(15, w2=0.0))
            if s.step().status is not StepStatus.RUNNING:
                break
            path.append(s.position)
        return np.array(path), seen

    law = HybridConfig(w2=0.3, learned_role='residual', model_every=1, backward_cos=-1.0)
    plain, _ = run(law)
    watched, seen = run(law, previews=(0, 30, 60))
    np.testing.assert_array_equal(watched, plain)  # previews leave the stepper as it was
    for k, (own, alone) in seen.items():
        np.testing.assert_array_equal(own, plain[k:k + len(own)])
        assert len(own) == 16 and not np.array_equal(own, alone)
    # from the start both laws are in the same state: the w2=0 preview is the w2=0 rollout
    ablation, _ = run(HybridConfig(w2=0.0))
    np.testing.assert_array_equal(seen[0][1], ablation[:16])
    with pytest.raises(ValueError, match='shield'):
        s = HybridStepper(HybridConfig(shield=False))
        s.reset(terrain, start, goal, seed=0)
        s.preview(3)


def test_learned_smoothing_low_passes_the_learned_direction():
    """``learned_smoothing`` g: each valid learned direction is the unit of g * the last one +
    (1 - g) * the model's, with the model's length; 0 is the model's own direction."""
    cfg = HybridConfig(w2=0.3, learned_smoothing=0.4)
    s = HybridStepper(cfg)
    first = s._smoothed(np.array([2.0, 0.0]))
    np.testing.assert_allclose(first, [2.0, 0.0])     # nothing to smooth toward yet
    second = s._smoothed(np.array([0.0, 3.0]))
    u = 0.4 * np.array([1.0, 0.0]) + 0.6 * np.array([0.0, 1.0])
    np.testing.assert_allclose(second, 3.0 * u / np.linalg.norm(u))
    plain = HybridStepper(HybridConfig(w2=0.3))
    plain._smoothed(np.array([2.0, 0.0]))
    np.testing.assert_array_equal(plain._smoothed(np.array([0.0, 3.0])), [0.0, 3.0])


def test_the_shield_never_steps_off_the_grid():
    """A free step that would leave the grid is refused: the stepper clamps positions onto the
    grid, and a clamped endpoint's segment is one the shield never checked (it clipped an
    unsafe corner next to the grid's edge on a held-out seabed)."""
    blocked = np.zeros((12, 12), dtype=np.uint8)
    blocked[4, 1] = 1                          # beside the edge, just off the straight way
    dx, dy, ok = shield_step(blocked, 0.4, 5.6, -0.8, -1.8, np.radians(10.0), 1.0)
    assert ok
    qx, qy = 0.4 + dx, 5.6 + dy
    assert 0.0 <= qx <= 11.0 and 0.0 <= qy <= 11.0
    assert segment_is_free(blocked, 0.4, 5.6, qx, qy)
