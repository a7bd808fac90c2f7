"""FlatParameters: a team's q-network parameters as views of the one tensor its optimizer steps."""

import numpy as np
import torch as th

from sb3_nsr import QMIX, VDN
from sb3_nsr.common.flat_parameters import FlatParameters

SMALL = dict(learning_starts=50, buffer_size=2_000, batch_size=16, train_freq=4, target_update_interval=100)


def test_parameters_are_views_of_the_flat_tensor():
    th.manual_seed(0)
    module = th.nn.Sequential(th.nn.Linear(3, 4), th.nn.ReLU(), th.nn.Linear(4, 2))
    before = {name: value.clone() for name, value in module.state_dict().items()}
    flat = FlatParameters(module)
    assert flat.flat.numel() == 3 * 4 + 4 + 4 * 2 + 2 and flat.is_intact
    assert all(th.equal(before[name], value) for name, value in module.state_dict().items())
    with th.no_grad():
        flat.flat.add_(1.0)
    assert th.equal(module[0].weight, before["0.weight"] + 1)
    module.load_state_dict(before)
    assert th.equal(flat.flat[:12].view(4, 3), before["0.weight"])


def test_gathered_gradient_is_the_parameters_gradients_in_order():
    th.manual_seed(0)
    module = th.nn.Sequential(th.nn.Linear(3, 4), th.nn.Linear(4, 2), th.nn.Linear(2, 2))
    flat = FlatParameters(module)
    module[1](module[0](th.randn(5, 3))).sum().backward()  # the last layer gets no gradient
    expected = th.cat([p.grad.reshape(-1) for p in list(module.parameters())[:4]] + [th.zeros(2 * 2 + 2)])
    flat.gather_gradients()
    assert th.equal(flat.flat.grad, expected)
    assert all(p.grad is None for p in module.parameters())


def test_optimizer_steps_the_flat_tensor_and_the_network_follows():
    model = QMIX("MlpPolicy", "GridWorldMap1-v0", seed=0, **SMALL)
    (flat,) = model.policy.optimizer.param_groups[0]["params"]
    assert flat is model.policy.flat_parameters.flat
    assert flat.numel() == sum(p.numel() for p in model.q_net.parameters())
    obs = model.env.reset()
    q_before = model.q_net(th.as_tensor(obs["obs"])).detach()
    model.learn(200)
    assert model.policy.flat_parameters.is_intact
    assert not th.equal(model.q_net(th.as_tensor(obs["obs"])).detach(), q_before)
    # Acting reads the same live weights through numpy.
    np.testing.assert_allclose(model.q_net.agents.numpy_q_values(obs["obs"]), model.q_net(th.as_tensor(obs["obs"])).detach().numpy(), rtol=1e-5, atol=1e-5)


def test_moving_the_policy_rebuilds_the_flat_tensor_and_keeps_the_optimizer_state():
    model = VDN("MlpPolicy", "GridWorldMap1-v0", seed=0, **SMALL)
    model.learn(200)
    policy = model.policy
    old_flat = policy.flat_parameters.flat
    moments = policy.optimizer.state[old_flat]["exp_avg"].clone()
    policy.double()  # new tensors for every parameter, as a move to another device makes
    new_flat = policy.flat_parameters.flat
    assert new_flat is not old_flat and new_flat.dtype == th.float64 and policy.flat_parameters.is_intact
    assert policy.optimizer.param_groups[0]["params"] == [new_flat]
    moved = policy.optimizer.state[new_flat]["exp_avg"]
    assert moved.dtype == th.float64 and th.equal(moved.float(), moments)
    assert th.equal(new_flat[: policy.q_net.agents.heads[0][0].weight.numel()].float(), old_flat[: policy.q_net.agents.heads[0][0].weight.numel()])
