"""The training side: the field expert, DAgger labels, and the layering of core/learning."""
from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from auv_planner_ros.core.geometry import path_is_free, path_length
from auv_planner_ros.core.learning.model import ModelConfig
from auv_planner_ros.core.terrain import Terrain
from auv_planner_ros.training.dagger import rollout_states
from auv_planner_ros.training.expert import clip_to_cone, FieldExpert

PKG = Path(__file__).resolve().parents[1] / 'auv_planner_ros'


def _wall() -> Terrain:
    blocked = np.zeros((60, 60), dtype=bool)
    blocked[10:50, 28:32] = True  # a wall between start and goal, open above and below
    return Terrain.from_occupancy(blocked)


def test_expert_path_is_safe_and_near_the_exact_optimum():
    t = _wall()
    start, goal = (5.0, 30.0), (55.0, 30.0)
    path = FieldExpert(t, goal, lookahead=64).path(start, 2.0)
    assert path is not None and np.allclose(path[0], start) and np.allclose(path[-1], goal)
    assert path_is_free(t.unsafe_u8, path)
    # The shortest safe path passes the wall's nearer end (rows 10..49 are blocked over
    # x in [27.5, 31.5], so y = 49.5 is its lower edge): over its two corners there.
    exact = (np.hypot(27.5 - 5.0, 49.5 - 30.0) + 4.0 + np.hypot(55.0 - 31.5, 49.5 - 30.0))
    assert exact - 1e-6 <= path_length(path) <= 1.03 * exact


def test_expert_heading_points_around_the_obstacle_and_stays_in_the_cone():
    t = _wall()
    goal = (55.0, 30.0)
    ex = FieldExpert(t, goal, lookahead=64, cone_deg=55.0)
    u = ex.heading((20.0, 30.0), cone=False)
    assert abs(u[1]) > 0.5  # straight ahead is the wall: the expert turns up or down
    v = ex.heading((20.0, 30.0))
    cos = v @ np.array([1.0, 0.0])
    assert cos >= np.cos(np.radians(55.0)) - 1e-9 and np.sign(v[1]) == np.sign(u[1])
    assert ex.heading((30.0, 30.0)) is None  # inside the wall: no label
    np.testing.assert_allclose(clip_to_cone(np.array([0.0, 1.0]), np.array([1.0, 0.0]), 90.0),
                               [0.0, 1.0], atol=1e-12)


def test_margin_expert_keeps_its_margin_where_it_can_and_the_plain_heading_inside_it():
    t = _wall()
    start, goal = (5.0, 30.0), (55.0, 30.0)
    plain = FieldExpert(t, goal, lookahead=64)
    wide = FieldExpert(t, goal, lookahead=64, margin=3.0)
    path = wide.path(start, 0.5)
    assert path is not None and np.allclose(path[-1], goal) and path_is_free(t.unsafe_u8, path)
    # The shortest path grazes the wall's lower end (row 49, columns 28-31); the margin's
    # passes >= 3 cells below its cell centres.
    end = np.array([29.5, 49.0])
    gap = np.hypot(*(path - end).T).min()
    gap0 = np.hypot(*(plain.path(start, 0.5) - end).T).min()
    assert gap0 < 2.0 < 3.0 - 1e-6 <= gap
    assert path_length(path) > path_length(plain.path(start, 0.5))
    # Next to the wall (inside the margin) the plain expert's heading applies.
    near = (26.0, 40.0)
    np.testing.assert_allclose(wide.heading(near), plain.heading(near), atol=1e-12)


def test_safe_interval_and_the_losses_on_it_and_on_the_heading():
    import torch

    from auv_planner_ros.core.learning.dataset import encode_states
    from auv_planner_ros.core.learning.model import STTransformer
    from auv_planner_ros.core.learning.train import _loss, _tensors, TrainSpec

    t = _wall()
    goal = np.array([55.0, 30.0])
    # Before the wall's face (x = 27.5), the goal beyond it: the label's own step enters the
    # wall, so its sample is left unconstrained...
    cfg = ModelConfig()
    up = np.array([0.0, 1.0]) @ np.array([[0.5, -np.sqrt(0.75)], [np.sqrt(0.75), 0.5]])
    s = encode_states(cfg, t.elevation, t.tau, [np.array([[20.0, 30.0], [26.0, 30.0]])],
                      np.array([5.0, 30.0]), goal, [up], blocked=t.unsafe_u8)
    lo, hi = s.bounds[0]
    assert math.isclose(math.atan2(up[1], up[0]), math.radians(30.0), abs_tol=1e-9)
    assert lo == -math.pi and hi == math.pi  # the label's own step enters: no constraint
    # ...and in open water the interval is the whole cone.
    s = encode_states(cfg, t.elevation, t.tau, [np.array([[5.0, 5.0], [8.0, 5.0]])],
                      np.array([5.0, 5.0]), np.array([20.0, 5.0]), [np.array([1.0, 0.0])],
                      blocked=t.unsafe_u8)
    np.testing.assert_allclose(s.bounds[0], [-math.pi / 3, math.pi / 3], atol=1e-6)
    # Beside the wall's face, going along it: the headings toward the wall (on the right,
    # negative angles) are cut off, those away from it are not.
    s = encode_states(cfg, t.elevation, t.tau, [np.array([[26.5, 17.0], [26.5, 20.0]])],
                      np.array([26.5, 5.0]), np.array([26.5, 55.0]), [np.array([0.0, 1.0])],
                      blocked=t.unsafe_u8)
    lo, hi = s.bounds[0]
    assert -math.pi / 3 < lo < -math.radians(10.0) and math.isclose(hi, math.pi / 3, rel_tol=1e-6)
    # The hinge adds loss only with its weight, and only for headings outside the interval.
    model = STTransformer(cfg).eval()
    plain, safe = TrainSpec(), TrainSpec(safety_weight=5.0, safety_margin_deg=10.0)
    with torch.no_grad():
        a = float(_loss(model, _tensors(s, plain), plain))
        b = float(_loss(model, _tensors(s, safe), safe))
        pred = model(*(torch.from_numpy(x) for x in (s.traj, s.ctx, s.patch)))
    ang = math.atan2(float(pred[0, 1]), float(pred[0, 0]))
    m = min(math.radians(10.0), (hi - lo) / 2)
    gap = max(0.0, lo + m - ang) + max(0.0, ang - (hi - m))
    assert math.isclose(b, a + 5.0 * gap * gap, rel_tol=1e-4, abs_tol=1e-7)
    # The heading term adds the absolute angle to the label (straight along the wall here).
    turn = TrainSpec(angle_weight=0.5)
    with torch.no_grad():
        c = float(_loss(model, _tensors(s, turn), turn))
    assert math.isclose(c, a + 0.5 * abs(ang), rel_tol=1e-4, abs_tol=1e-7)


def test_successors_follow_their_samples_and_the_step_term_is_the_change_of_the_error():
    import torch

    from auv_planner_ros.core.learning.dataset import concat_samples, encode_states
    from auv_planner_ros.core.learning.model import STTransformer
    from auv_planner_ros.core.learning.train import _loss, _tensors, fit, TrainSpec

    t = _wall()
    cfg = ModelConfig()
    rng = np.random.default_rng(0)

    def episode(n: int, sequence: bool):
        ws = [np.cumsum(rng.uniform(0.5, 1.5, (cfg.window, 2)), axis=0) for _ in range(n)]
        hs = [h / np.linalg.norm(h) for h in rng.normal(size=(n, 2))]
        return encode_states(cfg, t.elevation, t.tau, ws, np.array([1.0, 1.0]),
                             np.array([55.0, 55.0]), hs, sequence=sequence)

    s = concat_samples([episode(3, True), episode(2, False), episode(4, True)])
    assert s.succ.tolist() == [1, 2, -1, -1, -1, 6, 7, 8, -1]
    part = s.take(np.array([8, 6, 5, 2, 1]))  # 5 -> 6 and 1 -> 2 stay pairs, 6 -> 7 is cut
    assert part.succ.tolist() == [-1, -1, 1, -1, 3]
    np.testing.assert_array_equal(part.target[2], s.target[5])
    # The term: weight x mean over the pairs of |error(next) - error(this)|^2, on top of MSE.
    model = STTransformer(cfg).eval()
    spec = TrainSpec(delta_weight=3.0)
    tr = _tensors(s, spec)
    has = torch.tensor([0, 1, 5, 6, 7])
    pairs = (torch.arange(5),) + tuple(x[has + 1] for x in tr)
    batch = tuple(x[has] for x in tr)
    with torch.no_grad():
        err = model(*tr[:3]) - tr[3]
        got = float(_loss(model, batch, spec, pairs))
    want = float((err[has] ** 2).mean() + 3.0 * ((err[has + 1] - err[has]) ** 2).sum(1).mean())
    assert math.isclose(got, want, rel_tol=1e-5)
    with pytest.raises(ValueError, match='successors'):
        fit(STTransformer(cfg), episode(3, False), episode(2, False), spec)


def test_rollout_states_are_labelled_and_skip_unsafe_ones():
    t = _wall()
    goal = (55.0, 30.0)
    ex = FieldExpert(t, goal)
    straight = np.stack([np.linspace(5.0, 55.0, 26), np.full(26, 30.0)], axis=1)
    cfg = ModelConfig()
    windows, headings = rollout_states(cfg, straight, ex)
    assert 0 < len(windows) < len(straight) - 1  # the states inside the wall are left out
    assert all(len(w) <= cfg.window and t.is_safe_point(w[-1]) for w in windows)
    assert all(abs(np.hypot(*h) - 1.0) < 1e-9 for h in headings)


def test_core_learning_imports_no_planner():
    for f in (PKG / 'core' / 'learning').glob('*.py'):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                mod = ('.' * node.level) + (node.module or '')
                assert 'planners' not in mod and 'training' not in mod, (f.name, mod)


def test_cone_expert_stays_in_the_cone_and_prefers_the_way_around():
    """A wall across the way, open at one end: within the cone the expert goes around it
    (no collision) when the cone allows, and every labelled heading lies in the cone."""
    from auv_planner_ros.training.cone_expert import ConeExpert

    blocked = np.zeros((80, 80), dtype=bool)
    blocked[30:70, 38:42] = True  # open above row 30
    t = Terrain.from_occupancy(blocked)
    start, goal = (5.0, 45.0), (75.0, 45.0)
    ex = ConeExpert(t, goal, cone_deg=55.0)
    path = ex.path(start, 2.0)
    assert path is not None and path_is_free(t.unsafe_u8, path)
    for p in path[:-1]:
        u = ex.heading(p)
        g = np.asarray(goal) - p
        assert u @ g / np.hypot(*g) >= np.cos(np.radians(55.0)) - 1e-9
    # Inside the wall the expert still knows the least-collision way on.
    assert ex.heading((40.0, 50.0)) is not None


def test_oracles_steer_the_hybrid_and_turning_by_cause_adds_up():
    """The oracle learned terms reach the goal through the hybrid without a collision, and the
    turning split by cause sums to the heading changes of the rollout's steps."""
    from auv_planner_ros.core.metrics import evaluate_path
    from auv_planner_ros.core.planners.base import rollout
    from auv_planner_ros.core.planners.hybrid import HybridConfig, HybridStepper
    from auv_planner_ros.training.oracle import AimOracle, FieldOracle, Pursuit, turning_by_cause

    t = _wall()
    start, goal = np.array([5.0, 30.0]), np.array([55.0, 30.0])
    base = HybridConfig(w2=0.0)
    own, ok, _ = rollout(HybridStepper(base), t, start, goal, seed=0, max_steps=2000)
    assert ok
    for role in ('blend', 'residual', 'carrot'):
        cfg = HybridConfig(model_every=1, backward_cos=-1.0, learned_role=role, w2=0.7)
        for oracle in (FieldOracle(t, goal), AimOracle(Pursuit(t, own))):
            path, ok, _ = rollout(HybridStepper(cfg, oracle), t, start, goal, seed=0,
                                  max_steps=2000)
            m = evaluate_path(t, path, goal, start=start)
            assert ok and m.success and m.collision_rate == 0.0
    causes = turning_by_cause(t, start, goal, config=base)
    assert set(causes) <= {'blended step', 'carrot switch', 'shield deflection',
                           'field change', 'escape', 'arrival', 'recovery'}
    d = np.diff(own, axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 0]
    h = np.arctan2(d[:, 1], d[:, 0])
    steps = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi).sum()
    assert sum(causes.values()) == pytest.approx(steps, abs=1e-6)


def test_class_gap_tells_which_side_of_each_region_a_path_passes():
    """Two paths round a block on different sides differ by that block's cells; on the same
    side, or round a second region both avoid alike, they are in one class. The exact optimum
    over the wall turns no more than the hybrid does on the same map."""
    from auv_planner_ros.core.metrics import evaluate_path
    from auv_planner_ros.core.planners import make_planner
    from auv_planner_ros.core.metrics import turning
    from auv_planner_ros.training.turn_bound import class_floor, class_gap, parse_seeds

    u = np.zeros((40, 40), dtype=bool)
    u[15:25, 18:22] = True   # a 10 x 4 block between start and goal
    u[2:4, 2:5] = True       # a 6-cell region far off both paths
    t = Terrain.from_occupancy(u)
    above = np.array([[5.0, 20.0], [20.0, 30.0], [35.0, 20.0]])
    above2 = np.array([[5.0, 20.0], [15.0, 28.0], [25.0, 28.0], [35.0, 20.0]])
    below = np.array([[5.0, 20.0], [20.0, 10.0], [35.0, 20.0]])
    assert class_gap(t, above, below) == 40
    assert class_gap(t, above, above2) == 0
    opt = make_planner('optimal_any_angle').plan(t, (5.0, 20.0), (35.0, 20.0), seed=0).path
    hyb = make_planner('hybrid_apf_st', w2=0.0).plan(t, (5.0, 20.0), (35.0, 20.0), seed=0).path
    m_opt, m_hyb = (evaluate_path(t, p, (35.0, 20.0)) for p in (opt, hyb))
    assert m_hyb.success and class_gap(t, hyb, opt) == 0
    assert m_opt.turning <= m_hyb.turning + 1e-9
    # Round the side the optimum does not take, the floor is that class's taut string.
    other = below if class_gap(t, above, opt) == 0 else above
    floor, removed = class_floor(t, other, opt)
    assert removed == 1 and floor is not None
    assert turning(floor)[0] <= evaluate_path(t, other, (35.0, 20.0)).turning
    assert parse_seeds('0,3-5') == [0, 3, 4, 5]


def test_residual_direction_turns_the_blend_onto_the_heading():
    """Within w2's reach the blend (after the momentum update) points exactly along the wanted
    heading; beyond it the learned term pushes straight against the across component."""
    from auv_planner_ros.core.planners.hybrid_shield import residual_direction

    a = np.array([0.8, 0.0])
    for ang in (0.2, 0.4, -0.7):
        h = np.array([np.cos(ang), np.sin(ang)])
        v = np.array([0.6, -0.3])
        d = np.array(residual_direction(a[0], a[1], h[0], h[1], v[0], v[1], 0.5, 0.7))
        assert np.hypot(*d) == pytest.approx(1.0)
        blend = a + 0.7 * d
        nv = 0.5 * v + 0.5 * blend / np.hypot(*blend)
        assert nv[0] * h[1] - nv[1] * h[0] == pytest.approx(0.0, abs=1e-9) and nv @ h > 0
    d = residual_direction(0.8, 0.6, 0.0, 1.0, 0.0, 0.0, 0.0, 0.15)
    assert d == pytest.approx((-1.0, 0.0))


def test_learned_roles_are_one_law_without_the_learned_term():
    """w2 = 0 is today's law in every role: the same path, bit for bit."""
    from auv_planner_ros.core.planners.base import rollout
    from auv_planner_ros.core.planners.hybrid import HybridConfig, HybridStepper

    t = _wall()
    start, goal = np.array([5.0, 30.0]), np.array([55.0, 30.0])
    paths = [rollout(HybridStepper(HybridConfig(w2=0.0, learned_role=role)), t, start, goal,
                     seed=0, max_steps=2000)[0] for role in ('blend', 'residual', 'carrot')]
    assert all(np.array_equal(paths[0], p) for p in paths[1:])


@pytest.mark.parametrize('label, delta', [('reference', 0.0), ('preview', 1.0)])
def test_hybrid_model_training_is_deterministic(tmp_path, label, delta):
    """The hybrid's own model on a tiny config, twice: byte-identical weights (with the
    step-to-step term too); the card says what went in and the model reads the carrot as its
    first context point, the route beyond it as its second."""
    from auv_planner_ros.core.learning.weights import load_weights
    from auv_planner_ros.training.hybrid_model import (HybridDataSpec, train_hybrid_model,
                                                       WEIGHTS_NAME)

    spec = HybridDataSpec(n_maps=1, sizes=(96,), pairs_per_map=0, max_steps=800, label=label,
                          preview_steps=20)
    cards = [train_hybrid_model(tmp_path / k, spec=spec, epochs=1, dagger_rounds=1,
                                dagger_epochs=1, delta_weight=delta) for k in ('a', 'b')]
    assert cards[0]['weights_sha256'] == cards[1]['weights_sha256']
    assert cards[0]['training']['delta_weight'] == delta
    assert ('change of the error' in cards[0]['training']['loss']) == (delta > 0)
    assert cards[0]['data']['samples'] > 0 and len(cards[0]['data']['rounds']) == 2
    cfg, _ = load_weights(tmp_path / 'a' / WEIGHTS_NAME)
    assert cfg.context == 'carrot+route'  # the carrot, and the route beyond it


def test_an_ensemble_of_the_hybrid_is_its_seeds_models_whatever_the_workers(tmp_path):
    """``--members 2 --seed 1``: the models of seeds 2 and 3, trained two processes at a
    time, byte-identical to seed 3 trained alone; the ensemble drives the hybrid."""
    from auv_planner_ros.core.learning.weights import load_members, sha256_file
    from auv_planner_ros.core.planners.base import rollout
    from auv_planner_ros.core.planners.hybrid import HybridConfig, HybridStepper
    from auv_planner_ros.core.scenarios import scaled_scenario, SCENARIOS
    from auv_planner_ros.core.seabed import generate_seabed
    from auv_planner_ros.training.hybrid_model import (HybridDataSpec, RESIDUAL_OPTIONS,
                                                       train_hybrid_ensemble,
                                                       train_hybrid_model, WEIGHTS_NAME)

    spec = HybridDataSpec(n_maps=1, sizes=(96,), pairs_per_map=0, max_steps=800,
                          label='preview', preview_steps=20)
    kw = dict(epochs=1, dagger_rounds=1, dagger_epochs=1)
    card = train_hybrid_ensemble(tmp_path / 'ens', members=2, seed=1, workers=2, spec=spec,
                                 **kw)
    alone = train_hybrid_model(tmp_path / 'alone', spec=HybridDataSpec(
        **{**spec.to_dict(), 'sizes': spec.sizes, 'seed': 3}), seed=3, **kw)
    assert card['ensemble']['member_seeds'] == [2, 3]
    assert card['ensemble']['members'][1]['weights_sha256'] == alone['weights_sha256']
    ens = tmp_path / 'ens' / WEIGHTS_NAME
    assert card['weights_sha256'] == sha256_file(ens) and len(load_members(ens)[1]) == 2
    # run again: the members trained with these options are kept, not trained anew
    files = sorted((tmp_path / 'ens' / 'members').glob(f'*/{WEIGHTS_NAME}'))
    stamps = [f.stat().st_mtime_ns for f in files]
    again = train_hybrid_ensemble(tmp_path / 'ens', members=2, seed=1, workers=1, spec=spec,
                                  **kw)
    assert again['weights_sha256'] == card['weights_sha256']
    assert again['members_train_seconds_total'] == card['members_train_seconds_total'] > 0
    assert [f.stat().st_mtime_ns for f in files] == stamps and len(files) == 2
    t = generate_seabed(96, 4)
    s = scaled_scenario(SCENARIOS['diagonal'], t.shape)
    path, ok, _ = rollout(HybridStepper(HybridConfig(**{**RESIDUAL_OPTIONS,
                                                        'weights': str(ens)})),
                          t, s.start, s.goal, seed=0, max_steps=800)
    assert ok and path_is_free(t.unsafe_u8, path)


def test_evaluate_runs_each_weights_file_in_the_rows_of_its_model():
    """The hybrid's own model goes to the hybrid's row, in the options it was trained under;
    the standalone model to the standalone's row and, while the hybrid blends it, the hybrid's."""
    from pathlib import Path

    from auv_planner_ros.core.learning.weights import HYBRID_WEIGHTS, SHIPPED_WEIGHTS
    from auv_planner_ros.core.variants import parse_variant
    from auv_planner_ros.training.evaluate import _weights_rows
    from auv_planner_ros.training.hybrid_model import RESIDUAL_OPTIONS

    _, (own,) = _weights_rows([Path(HYBRID_WEIGHTS)])
    opts = parse_variant(own['hybrid_apf_st'].split('@')[0]).options
    assert opts == {**RESIDUAL_OPTIONS, 'weights': str(HYBRID_WEIGHTS)}
    assert own['st_transformer'] == 'st_transformer'
    from auv_planner_ros.core.planners.hybrid import HybridConfig

    _, (st,) = _weights_rows([Path(SHIPPED_WEIGHTS)])
    assert 'weights=' in st['st_transformer']
    blends = HybridConfig().learned_role == 'blend'  # the default role reads which model
    assert ('weights=' in st['hybrid_apf_st']) == blends


def test_hybrid_weights_match_their_card_and_read_the_carrot():
    import json

    from auv_planner_ros.core.learning.weights import (HYBRID_CARD, HYBRID_WEIGHTS,
                                                       load_members, sha256_file)

    card = json.loads(HYBRID_CARD.read_text())
    assert card['weights_sha256'] == sha256_file(HYBRID_WEIGHTS)
    assert len(card['training_seeds']) == 3 and card['heldout']['episodes'] >= 250
    cfg, members = load_members(HYBRID_WEIGHTS)
    assert cfg.context in ('carrot', 'carrot+route')  # a hybrid's own model reads the carrot
    assert card['model_config']['context'] == cfg.context
    # an ensemble: one member per seed its card names, each as its own card says
    assert len(members) == len(card['ensemble']['member_seeds']) >= 2
    assert [m['seed'] for m in card['ensemble']['members']] == card['ensemble']['member_seeds']


def test_the_stepper_runs_a_python_predictor_as_it_runs_the_compiled_model():
    """An object with the predictor's interface drives the standalone stepper through the same
    move (validity test, unsafe-step test, fallback): wrapping the compiled model in one gives
    the compiled rollout's path, point for point."""
    from auv_planner_ros.core.learning.weights import make_predictor
    from auv_planner_ros.core.planners.base import rollout
    from auv_planner_ros.core.planners.st_transformer import (
        STTransformerConfig, STTransformerStepper)

    class Wrapped:
        def __init__(self, inner):
            self.inner, self.cfg = inner, inner.cfg

        def bind(self, terrain):
            self.inner.bind(terrain)

        def predict(self, window, start, goal):
            return self.inner.predict(window, start, goal)

    t = _wall()
    start, goal = np.array((5.0, 30.0)), np.array((55.0, 30.0))
    cfg = STTransformerConfig(model_every=2, max_steps=300)
    model = make_predictor()
    compiled = STTransformerStepper(cfg, model)
    compiled.reset(t, start, goal, seed=0)
    points, n = compiled.run(cfg.max_steps)
    python = rollout(STTransformerStepper(cfg, Wrapped(model)), t, start, goal, seed=0,
                     max_steps=cfg.max_steps)[0]
    np.testing.assert_array_equal(python[:n], points[:n])


def test_combined_expert_goes_around_and_its_oracle_drives_the_stepper_clear():
    """Where the cone allows the way around the wall, the combined expert's path (the expert
    driving the standalone stepper) reaches the goal without entering it, every heading in the
    cone; the string-pulled cone expert alone does too."""
    from auv_planner_ros.training.cone_expert import CombinedExpert, ConeExpert, stepper_path

    blocked = np.zeros((80, 80), dtype=bool)
    blocked[30:70, 38:42] = True  # open above row 30
    t = Terrain.from_occupancy(blocked)
    start, goal = (5.0, 45.0), (75.0, 45.0)
    for ex in (CombinedExpert(t, goal), ConeExpert(t, goal, pull=32)):
        path = stepper_path(ex, start, 2.0)
        assert path is not None and path_is_free(t.unsafe_u8, path)
        np.testing.assert_allclose(path[-1], goal)
        for p in path[:-1]:
            u = ex.heading(p)
            g = np.asarray(goal) - p
            assert u @ g / np.hypot(*g) >= np.cos(np.radians(55.0)) - 1e-9


def test_st_pilot_pairs_every_row_with_greedy_and_refuses_unknown_rows(capsys):
    from auv_planner_ros.training.st_pilot import main

    assert main(['--seeds', '1', '--size', '96', '--rows', 'oracle:combined']) == 0
    out = capsys.readouterr().out
    assert '5 episodes' in out and '| greedy | ' in out and '| oracle:combined | ' in out
    with pytest.raises(SystemExit) as e:
        main(['--seeds', '1', '--size', '96', '--rows', 'bogus'])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(['--seeds', '1', '--size', '96', '--rows', 'untrained@nonsense=1'])
    assert e.value.code == 2
    # with the search, the untrained model is the greedy rule (its predictions are refused)
    assert main(['--seeds', '1', '--size', '96', '--rows', 'untrained@search_deg=10']) == 0
    out = capsys.readouterr().out
    assert '| untrained@search_deg=10 | ' in out and '1.000 (1.000-1.000)' in out.split(
        '| untrained@search_deg=10 | ')[1].splitlines()[0]


def test_st_diagnosis_counts_entries_and_fits_the_shipped_model():
    from auv_planner_ros.training.st_diagnosis import entries, heading_fit

    r = entries('', [1], size=256)
    assert r.shape[1] == 3 and len(r) > 0
    assert np.all(np.abs(r[:, :2]) <= 180.0) and set(np.unique(r[:, 2])) <= {0.0, 1.0}
    f = heading_fit('', [0])  # a map the shipped model was trained on
    assert f['corr'] > 0.8 and 0.5 < f['slope'] < 1.2 and f['err_median_deg'] < 10.0


def test_the_standalone_search_fed_the_goal_direction_is_the_greedy_rule():
    """``search_deg``: a refused prediction first tries the headings around it within the
    validity cone, as ``greedy_heading`` does around the goal direction. Fed the goal direction
    itself, the standalone stepper with the greedy rule's increment *is* the greedy rule, point
    for point (to rounding), unchecked fallbacks included; without the search it runs into the
    wall."""
    from auv_planner_ros.core.metrics import evaluate_path
    from auv_planner_ros.core.planners import make_planner
    from auv_planner_ros.core.planners.base import rollout
    from auv_planner_ros.core.planners.st_transformer import (
        STTransformerConfig, STTransformerStepper)

    class Straight:
        cfg = ModelConfig()

        def bind(self, terrain):
            pass

        def predict(self, window, start, goal):
            p = np.asarray(window[-1], dtype=np.float64)
            return p + 2.0 * (goal - p) / np.hypot(*(goal - p))

    blocked = np.zeros((80, 80), dtype=bool)
    blocked[20:60, 38:42] = True  # beyond the cone's reach from the start's side
    blocked[10:14, 60:63] = True
    t = Terrain.from_occupancy(blocked)
    found = []
    for start, goal in (((5.0, 45.0), (75.0, 45.0)), ((5.0, 5.0), (75.0, 15.0))):
        start, goal = np.array(start), np.array(goal)
        greedy = make_planner('greedy_heading').plan(t, start, goal, seed=0)
        stepper = STTransformerStepper(STTransformerConfig(search_deg=10.0), Straight())
        path = rollout(stepper, t, start, goal, seed=0, max_steps=2000)[0]
        np.testing.assert_allclose(path, greedy.path, rtol=0, atol=1e-9)  # the unit vector
        assert stepper.stats()['fallbacks'] == greedy.info['fallbacks']  # is rounded twice
        found.append(stepper.stats()['searches'])
    assert found[0] == 0 and found[1] > 0  # the wall leaves the cone no way; the block does
    plain = rollout(STTransformerStepper(STTransformerConfig(), Straight()), t,
                    np.array((5.0, 5.0)), np.array((75.0, 15.0)), seed=0, max_steps=2000)[0]
    assert evaluate_path(t, plain, (75.0, 15.0)).collision_rate > \
        evaluate_path(t, greedy.path, (75.0, 15.0)).collision_rate


def test_heading_bins_learn_the_labels_bin_and_drive_the_stepper(capsys, tmp_path):
    """The bin head's targets peak at the label's bin and sum to one; the experiment's command
    fits both heads on one tiny map and prints every row paired with greedy."""
    import torch

    from auv_planner_ros.training.heading_bins import BinSpec, main, soft_bins

    spec = BinSpec()
    a = np.radians([-40.0, 0.0, 25.0])
    t = soft_bins(torch.tensor(np.stack([np.cos(a), np.sin(a)], 1), dtype=torch.float32), spec)
    assert torch.allclose(t.sum(1), torch.ones(3))
    assert [spec.centres[int(k)] for k in t.argmax(1)] == pytest.approx(list(a), abs=1e-6)
    assert main(['--out', str(tmp_path), '--maps', '1', '--epochs', '1', '--seeds', '1',
                 '--size', '96']) == 0
    assert (tmp_path / 'regression.pt').is_file()
    out = capsys.readouterr().out
    assert '| bins | ' in out and '| bins@search_deg=10 | ' in out and '5 episodes' in out


def test_the_local_field_expert_knows_only_what_it_sees():
    """Seeing the whole map it is the field expert; seeing 5 cells round the start it heads
    straight at the goal through a wall 25 cells on, and turns once the wall is in view."""
    from auv_planner_ros.training.expert import LocalFieldExpert

    t = _wall()  # a wall across columns 28-31, open above row 10 and below row 50
    start, goal = np.array((5.0, 30.0)), np.array((55.0, 30.0))
    full = FieldExpert(t, goal).heading(start)
    np.testing.assert_allclose(LocalFieldExpert(t, goal, radius=60).heading(start), full)
    near = LocalFieldExpert(t, goal, radius=5, refresh=1.0)
    np.testing.assert_allclose(near.heading(start), (1.0, 0.0), atol=1e-12)
    turned = near.heading(np.array((24.0, 30.0)))
    assert abs(turned[1]) > 0.5  # the wall is 4 cells ahead: round it
