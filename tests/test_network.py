"""The numpy network used in flight equals its torch definition (forward, gradients, adaptation)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import torch.nn.functional as F  # noqa: E402
from torch.func import functional_call, grad  # noqa: E402

from companion.learning.maml import _Forward, from_network, make_module, to_network  # noqa: E402
from companion.learning.network import Network  # noqa: E402

SIZES = (18, 40, 40, 6)


def _torch_pair(activation: str, seed: int = 0) -> tuple[Network, Any, dict[str, Any]]:
    torch.manual_seed(seed)
    module = _Forward(make_module(SIZES, activation)).double()
    params = {k: v.detach().clone() for k, v in module.named_parameters()}
    return to_network(params, SIZES, activation), module, params


@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_forward_and_gradients_equal_torch(activation: str) -> None:
    net, module, params = _torch_pair(activation)
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(20, SIZES[0])), rng.normal(size=(20, SIZES[-1]))
    xt, yt = torch.tensor(x), torch.tensor(y)
    out = functional_call(module, params, (xt,)).numpy()
    assert np.abs(net.forward(x) - out).max() < 1e-6

    def loss(p: dict[str, Any]) -> Any:
        return F.mse_loss(functional_call(module, p, (xt,)), yt)

    g = grad(loss)(params)
    value, gw, gb = net.loss_and_grads(x, y)
    assert value == pytest.approx(float(loss(params)), abs=1e-9)
    names = ["core.body.0", "core.body.2", "core.head"]
    for i, name in enumerate(names):
        assert np.abs(gw[i] - g[f"{name}.weight"].numpy().T).max() < 1e-6
        assert np.abs(gb[i] - g[f"{name}.bias"].numpy()).max() < 1e-6


def test_sgd_adaptation_equals_torch_inner_loop() -> None:
    """The paper's in-flight adaptation: 10 steps of size alpha, as the MAML inner loop does."""
    net, module, params = _torch_pair("relu", seed=3)
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=(20, SIZES[0])), rng.normal(size=(20, SIZES[-1]))
    xt, yt = torch.tensor(x), torch.tensor(y)

    def loss(p: dict[str, Any]) -> Any:
        return F.mse_loss(functional_call(module, p, (xt,)), yt)

    p = params
    for _ in range(10):
        g = grad(loss)(p)
        p = {k: p[k] - 0.05 * g[k] for k in p}
    adapted = net.sgd(x, y, 0.05, 10)
    assert np.abs(adapted.forward(x) - functional_call(module, p, (xt,)).numpy()).max() < 1e-6


def test_closed_form_adaptation_equals_the_torch_solve() -> None:
    net, module, params = _torch_pair("tanh", seed=4)
    rng = np.random.default_rng(5)
    x, y = rng.normal(size=(20, SIZES[0])), rng.normal(size=(20, SIZES[-1]))
    lam = 0.7
    body = module.core["body"]
    sub = {k[len("core.body."):]: v for k, v in params.items() if k.startswith("core.body.")}
    phi = torch.cat([functional_call(body, sub, (torch.tensor(x),)),
                     torch.ones(20, 1, dtype=torch.float64)], dim=1)
    w0 = torch.cat([params["core.head.weight"].T, params["core.head.bias"][None]], dim=0)
    a = phi.T @ phi + lam * torch.eye(41, dtype=torch.float64)
    w = w0 + torch.linalg.solve(a, phi.T @ (torch.tensor(y) - phi @ w0))
    expected = (phi @ w).numpy()
    assert np.abs(net.ridge_last_layer(x, y, lam).forward(x) - expected).max() < 1e-6


def test_round_trip_between_torch_and_numpy() -> None:
    net, _, _ = _torch_pair("relu", seed=6)
    back = to_network(from_network(net, ["core.body.0", "core.body.2", "core.head"]), SIZES, "relu")
    for a, b in zip(net.weights, back.weights, strict=True):
        assert np.abs(a - b).max() < 1e-6  # float32 on the way


def test_a_diverging_step_size_keeps_the_last_finite_weights() -> None:
    net, _, _ = _torch_pair("relu", seed=7)
    rng = np.random.default_rng(8)
    x, y = 50 * rng.normal(size=(20, SIZES[0])), rng.normal(size=(20, SIZES[-1]))
    adapted = net.sgd(x, y, alpha=1e6, steps=10)
    assert adapted.is_finite()
    assert np.isfinite(adapted.forward(x)).all()
