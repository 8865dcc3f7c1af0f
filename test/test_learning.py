"""The ST-Transformer: shapes, bounds, compiled forward, determinism, weights files, training."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from auv_planner_ros.core.errors import WeightsError
from auv_planner_ros.core.learning.fast import CompiledSTTransformer
from auv_planner_ros.core.learning.model import encode_inputs, ModelConfig, STTransformer
from auv_planner_ros.core.learning.train import _loss, _tensors, fit, TrainSpec
from auv_planner_ros.core.learning.weights import (
    FORMAT, load_model, load_weights, Predictor, save_weights, sha256_file, SHIPPED_CARD,
    SHIPPED_WEIGHTS, untrained_model)
from auv_planner_ros.training.dagger import DaggerSpec
from auv_planner_ros.training.dataset import DatasetSpec, expert_samples
from auv_planner_ros.training.pipeline import PipelineSpec, train_pipeline

TINY_DATA = DatasetSpec(n_maps=1, sizes=(64,), pairs_per_map=3, seed=0)


def build_dataset(cfg, spec):
    return expert_samples(cfg, spec)


def _random_batch(cfg: ModelConfig, b: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    traj = torch.randn(b, cfg.window, 2, generator=g) * 3.0
    ctx = torch.randn(b, 6, generator=g)
    patch = torch.rand(b, cfg.channels, cfg.patch, cfg.patch, generator=g) - 0.5
    return traj, ctx, patch


@pytest.mark.parametrize('use_terrain', [True, False])
def test_forward_shape_and_tanh_bound(use_terrain):
    cfg = ModelConfig(use_terrain=use_terrain)
    model = untrained_model(0, cfg)
    traj, ctx, patch = _random_batch(cfg, 7)
    with torch.no_grad():
        y = model(traj * 100.0, ctx, patch if use_terrain else None)
    assert y.shape == (7, 2)
    assert torch.all(y.abs() <= 1.0)


@pytest.mark.parametrize('use_terrain, wide', [(True, 0.0), (True, 16.0), (False, 0.0)])
def test_compiled_forward_matches_torch(use_terrain, wide):
    cfg = ModelConfig(use_terrain=use_terrain, wide_stride=wide)
    model = untrained_model(5, cfg)
    fast = CompiledSTTransformer(cfg, model.state_dict())
    traj, ctx, patch = _random_batch(cfg, 3, seed=1)
    with torch.no_grad():
        ref = model(traj, ctx, patch if use_terrain else None).numpy()
    for i in range(3):
        got = fast(traj[i].numpy(), ctx[i].numpy(), patch[i].numpy() if use_terrain else None)
        np.testing.assert_allclose(got, ref[i], atol=2e-5)


def test_predictor_decodes_the_model_output_into_the_world():
    """Predictor.predict (one compiled call) = torch's output rotated back and scaled; a
    terrain model must be bound to a terrain first."""
    window = np.cumsum(np.ones((5, 2)), axis=0) + 10.0
    start, goal = np.zeros(2), np.array([50.0, 20.0])
    cfg = ModelConfig(use_terrain=False)
    model = untrained_model(3, cfg)
    traj, ctx, _, rot = encode_inputs(cfg, window, start, goal, None)
    with torch.no_grad():
        y = model(torch.tensor(traj[None]).float(), torch.tensor(ctx[None]).float()).numpy()[0]
    got = Predictor(cfg, model.state_dict()).predict(window, start, goal)
    np.testing.assert_allclose(got, window[-1] + cfg.out_scale * rot @ y, atol=1e-5)
    with pytest.raises(RuntimeError, match='bind'):
        Predictor(ModelConfig(), untrained_model(3).state_dict()).predict(window, start, goal)


def test_features_are_goal_aligned_and_bounded_window():
    cfg = ModelConfig()
    elev = np.zeros((50, 50))
    long_traj = np.stack([np.arange(40.0), np.full(40, 10.0)], axis=1)
    traj, ctx, patch, rot = encode_inputs(cfg, long_traj, long_traj[0], np.array([39.0, 30.0]),
                                          elev, 0.6)
    assert traj.shape == (cfg.window, 2)
    assert patch.shape == (cfg.channels, cfg.patch, cfg.patch)
    np.testing.assert_allclose(traj[-1], 0.0)
    np.testing.assert_allclose(ctx[3:5], [1.0, 0.0], atol=1e-12)  # goal lies on the +x axis
    np.testing.assert_allclose(rot @ np.array([1.0, 0.0]), [0.0, 1.0], atol=1e-12)
    # A short history is front-padded, never longer than the window.
    short, _, _, _ = encode_inputs(cfg, long_traj[:3], long_traj[0], np.array([39.0, 30.0]),
                                   elev, 0.6)
    assert short.shape == (cfg.window, 2)
    # Off-grid samples read as unsafe (+0.5), safe flat ground as -tau.
    _, _, edge, _ = encode_inputs(cfg, np.array([[0.0, 0.0]]), np.zeros(2),
                                  np.array([10.0, 0.0]), elev, 0.6)
    assert edge.max() == pytest.approx(0.5) and edge.min() == pytest.approx(-0.5)


def test_bilinear_terrain_samples_are_continuous_in_the_position():
    """'bilinear' reads the nearest cell exactly at cell centres and moves smoothly in between;
    'nearest' jumps a whole cell's difference at the half-cell boundary."""
    rng = np.random.default_rng(3)
    elev = rng.uniform(0.0, 1.0, (80, 80))
    goal = np.array([70.0, 40.0])
    near, bil = ModelConfig(), ModelConfig(sampling='bilinear')
    at_centre = np.array([[40.0, 40.0]])
    a = encode_inputs(near, at_centre, np.zeros(2), goal, elev, 0.5)[2]
    b = encode_inputs(bil, at_centre, np.zeros(2), goal, elev, 0.5)[2]
    np.testing.assert_allclose(a, b, atol=1e-12)

    def jump(cfg):
        lo = encode_inputs(cfg, np.array([[40.49, 40.0]]), np.zeros(2), goal, elev, 0.5)[2]
        hi = encode_inputs(cfg, np.array([[40.51, 40.0]]), np.zeros(2), goal, elev, 0.5)[2]
        return np.abs(hi - lo).max()
    assert jump(bil) < 0.02 < jump(near)
    assert ModelConfig.from_dict({'window': 12}).sampling == 'nearest'  # older weights files
    with pytest.raises(ValueError, match='sampling'):
        STTransformer(ModelConfig(sampling='cubic'))


def test_untrained_model_is_deterministic():
    a = untrained_model(3).state_dict()
    b = untrained_model(3).state_dict()
    c = untrained_model(4).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_weights_round_trip_weights_only(tmp_path):
    model = untrained_model(1)
    path = tmp_path / 'm.pt'
    sha = save_weights(model, path)
    assert sha == sha256_file(path)
    blob = torch.load(path, weights_only=True)  # no pickled objects inside
    assert set(blob) == {'format', 'config', 'state_dict'}
    cfg, sd = load_weights(path)
    assert cfg == model.cfg
    loaded = load_model(path)
    traj, ctx, patch = _random_batch(cfg, 2)
    with torch.no_grad():
        torch.testing.assert_close(loaded(traj, ctx, patch), model(traj, ctx, patch))


def test_dataset_is_deterministic_and_avoids_evaluation_seeds():
    cfg = ModelConfig()
    a = build_dataset(cfg, TINY_DATA)
    b = build_dataset(cfg, TINY_DATA)
    assert len(a) > 50
    for name in ('traj', 'ctx', 'patch', 'target'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.all(np.abs(a.target) < 1.0)  # every expert step fits the tanh range
    assert min(TINY_DATA.map_seeds()) >= 10_000  # evaluation seeds lie below
    with pytest.raises(ValueError, match='reserved'):
        build_dataset(cfg, DatasetSpec(n_maps=1, sizes=(64,), seed_base=20))


def test_tiny_training_lowers_the_loss():
    cfg = ModelConfig()
    data = build_dataset(cfg, TINY_DATA)
    train, val = data.split(0.2, 0)
    torch.manual_seed(0)
    model = STTransformer(cfg)
    spec = TrainSpec(epochs=4, batch_size=64, lr=3e-3)
    with torch.no_grad():
        before = float(_loss(model.eval(), _tensors(val, spec), spec))
    history = fit(model, train, val, spec)
    assert history[-1]['val_loss'] < 0.7 * before
    assert history[-1]['train_loss'] < history[0]['train_loss']


def test_training_run_is_deterministic_and_writes_a_card(tmp_path):
    """Expert round + one DAgger round twice on a tiny config: byte-identical weights."""
    spec = TrainSpec(epochs=1, batch_size=128)
    cards = [train_pipeline(tmp_path / d, data=TINY_DATA, spec=spec,
                            dagger=DaggerSpec(rounds=1),
                            pipe=PipelineSpec(workers=0, dagger_epochs=1))
             for d in ('a', 'b')]
    assert cards[0]['weights_sha256'] == cards[1]['weights_sha256']
    assert (tmp_path / 'a' / 'st_transformer.pt').read_bytes() == \
        (tmp_path / 'b' / 'st_transformer.pt').read_bytes()
    on_disk = json.loads((tmp_path / 'a' / 'st_transformer.card.json').read_text())
    assert on_disk['weights_sha256'] == sha256_file(tmp_path / 'a' / 'st_transformer.pt')
    rounds = on_disk['data']['rounds']
    assert [r['round'] for r in rounds] == [0, 1] and all(r['samples'] > 0 for r in rounds)
    assert on_disk['data']['samples'] == sum(r['samples'] for r in rounds)
    assert len(on_disk['losses']) == 2
    env = on_disk['environment']
    assert env['torch_threads'] == spec.threads and env['cpu'] and env['torch'] and env['numba']


def test_shipped_weights_load_and_match_their_card():
    assert SHIPPED_WEIGHTS.is_file() and SHIPPED_CARD.is_file()
    card = json.loads(SHIPPED_CARD.read_text())
    assert card['weights_sha256'] == sha256_file(SHIPPED_WEIGHTS)
    assert SHIPPED_WEIGHTS.stat().st_size <= 5 * 1024 * 1024
    cfg, sd = load_weights(SHIPPED_WEIGHTS)
    assert cfg == ModelConfig.from_dict(card['model_config'])
    model = load_model()
    assert model.n_parameters() == card['parameters']
    assert all(np.isfinite(v).all() for v in sd.values())


class _Boom:
    """Unpickling this would run os.system: load_weights must refuse it without running it."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os
        return (os.system, (f'touch {self.marker}',))


def test_load_weights_refuses_pickled_code_without_running_it(tmp_path):
    marker = tmp_path / 'ran'
    path = tmp_path / 'evil.pt'
    good = untrained_model(0)
    torch.save({'format': FORMAT, 'config': good.cfg.to_dict(), 'state_dict': good.state_dict(),
                'extra': _Boom(marker)}, path)
    with pytest.raises(WeightsError, match='pickled objects') as e:
        load_weights(path)
    assert '\n' not in str(e.value) and 'weights_only=False' not in str(e.value)
    assert not marker.exists()


@pytest.mark.parametrize('content, match', [
    (b'', 'empty'), (b'hello, not a model\n', 'not a loadable'),
    (b'PK\x03\x04 truncated zip', 'not a loadable')])
def test_load_weights_bad_files_raise_one_line(tmp_path, content, match):
    path = tmp_path / 'bad.pt'
    path.write_bytes(content)
    with pytest.raises(WeightsError, match=match) as e:
        load_weights(path)
    assert '\n' not in str(e.value)


def test_load_weights_wrong_config_or_shape(tmp_path):
    good = untrained_model(0)
    sd = good.state_dict()
    path = tmp_path / 'cfg.pt'
    torch.save({'format': FORMAT, 'config': {**good.cfg.to_dict(), 'patch': 4},
                'state_dict': sd}, path)
    with pytest.raises(WeightsError, match='config'):
        load_weights(path)
    bigger = {**good.cfg.to_dict(), 'd_model': 64}
    torch.save({'format': FORMAT, 'config': bigger, 'state_dict': sd}, path)
    with pytest.raises(WeightsError, match='do not fit'):
        load_weights(path)
    torch.save({'format': FORMAT, 'config': good.cfg.to_dict(),
                'state_dict': {k: v for k, v in list(sd.items())[1:]}}, path)
    with pytest.raises(WeightsError, match='do not fit'):
        load_weights(path)


def test_an_ensemble_file_predicts_the_mean_of_its_members(tmp_path):
    from auv_planner_ros.core.learning.weights import (EnsemblePredictor, load_members,
                                                       make_predictor, save_ensemble)
    from auv_planner_ros.core.seabed import generate_seabed

    files = []
    for seed in (1, 2, 3):
        files.append(tmp_path / f'm{seed}.pt')
        save_weights(untrained_model(seed), files[-1])
    path = tmp_path / 'ens.pt'
    sha = save_ensemble(files, path)
    assert sha == sha256_file(path)
    blob = torch.load(path, weights_only=True)  # tensors and primitive types only
    assert set(blob) == {'format', 'config', 'members'} and len(blob['members']) == 3
    cfg, sds = load_members(path)
    assert len(sds) == 3 and cfg == untrained_model(1).cfg
    with pytest.raises(WeightsError, match='ensemble of 3'):
        load_weights(path)  # no single model
    ens = make_predictor(weights=str(path))
    singles = [make_predictor(weights=str(f)) for f in files]
    assert isinstance(ens, EnsemblePredictor) and not isinstance(singles[0], EnsemblePredictor)
    t = generate_seabed(64, 5)
    for p in [ens, *singles]:
        p.bind(t)
    window = np.cumsum(np.full((cfg.window, 2), 0.7), axis=0) + 10.0
    start, goal = np.array([5.0, 5.0]), np.array([60.0, 40.0])
    outs = np.array([p.predict(window, start, goal) for p in singles])
    np.testing.assert_allclose(ens.predict(window, start, goal), outs.mean(axis=0),
                               rtol=0, atol=1e-12)
    assert np.ptp(outs[:, 0]) > 1e-3  # the members differ: the mean is not one of them
    # the one compiled call gives, bit for bit, each member's own prediction averaged
    rng = np.random.default_rng(4)
    for n in (1, 5, cfg.window, cfg.window + 7):
        w = np.cumsum(rng.uniform(-1.5, 2.0, size=(n, 2)), axis=0) + 20.0
        assert np.array_equal(ens.predict(w, start, goal), ens.predict_each(w, start, goal))
    # members of different configs, and an ensemble of one, are refused
    save_weights(untrained_model(0, ModelConfig(d_model=16, ff_dim=32)), tmp_path / 'o.pt')
    with pytest.raises(WeightsError, match='share one model config'):
        save_ensemble([files[0], tmp_path / 'o.pt'], tmp_path / 'bad.pt')
    with pytest.raises(WeightsError, match='at least two'):
        save_ensemble(files[:1], tmp_path / 'bad.pt')


def test_train_command_sizes_the_model_and_its_card_records_the_command(tmp_path):
    """``auv-planner train`` with a small width: the card says the model it wrote and the
    command line that wrote it."""
    from auv_planner_ros.cli import main as cli_main

    argv = ['train', '--out', str(tmp_path), '--maps', '1', '--sizes', '64', '--pairs', '2',
            '--epochs', '1', '--dagger-rounds', '0', '--d-model', '16', '--ff-dim', '24',
            '--layers', '1', '--patch', '7', '--quiet']
    assert cli_main(argv) == 0
    card = json.loads((tmp_path / 'st_transformer.card.json').read_text())
    assert card['command'] == 'auv-planner ' + ' '.join(argv)
    cfg, _ = load_weights(tmp_path / 'st_transformer.pt')
    assert (cfg.d_model, cfg.ff_dim, cfg.n_layers, cfg.patch) == (16, 24, 1, 7)
    assert card['model_config']['d_model'] == 16
    assert cli_main(['train', '--out', str(tmp_path), '--d-model', '18']) == 1
    assert cli_main(['train', '--out', str(tmp_path), '--patch', '8']) == 1


def test_a_card_lists_each_evaluated_weights_file_with_its_training_and_figures(tmp_path):
    """The held-out block's files, each with the card its training wrote beside it: seed,
    members, samples and the figures that judge it, as the block has them."""
    from auv_planner_ros.core.learning.weights import HYBRID_CARD, HYBRID_WEIGHTS
    from auv_planner_ros.training.evaluate import training_seeds, update_card

    shutil.copy(HYBRID_WEIGHTS, tmp_path / 'm.pt')
    shutil.copy(HYBRID_CARD, tmp_path / 'm.card.json')
    card = json.loads(HYBRID_CARD.read_text())
    block = json.loads(json.dumps(card['heldout']))
    block['per_weights'][0]['weights'] = str(tmp_path / 'm.pt')
    block['per_weights'][1]['weights'] = str(tmp_path / 'gone.pt')
    rows = training_seeds(block)
    shas = [p['weights_sha256'] for p in block['per_weights']]
    assert [r['weights_sha256'] for r in rows] == shas
    first = rows[0]
    assert first['seed'] == card['ensemble']['seed']
    assert first['member_seeds'] == card['ensemble']['member_seeds']
    assert first['samples'] == card['data']['samples']
    paired = block['per_weights'][0]['paired']['hybrid_apf_st / hybrid_apf_st[w2=0]']
    assert first['heldout_vs_w2_0']['turning'] == round(paired['turning']['ratio'], 4)
    assert 'seed' not in rows[1] and 'heldout_vs_w2_0' in rows[1]  # no card, its figures
    update_card(tmp_path / 'm.card.json', block)
    assert json.loads((tmp_path / 'm.card.json').read_text())['training_seeds'] == \
        json.loads(json.dumps(rows))
