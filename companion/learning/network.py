"""The paper's network in numpy: a small MLP, its loss gradient, and both adaptations.

One definition, shared by flight and evaluation. torch (offline, companion.learning.maml) trains
the same function; tests/test_network.py proves forward pass and gradients equal to 1e-6.
Weights are stored (in, out): y = act(x W + b).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
ACTIVATIONS = ("relu", "tanh")


@dataclass(frozen=True)
class Network:
    weights: tuple[Array, ...]  # (n_l, n_{l+1})
    biases: tuple[Array, ...]  # (n_{l+1},)
    activation: str = "relu"

    @property
    def sizes(self) -> tuple[int, ...]:
        return (self.weights[0].shape[0], *(w.shape[1] for w in self.weights))

    @staticmethod
    def init(sizes: tuple[int, ...], activation: str, rng: np.random.Generator) -> Network:
        """PyTorch's nn.Linear default initialization: U(-1/sqrt(fan_in), 1/sqrt(fan_in))."""
        ws, bs = [], []
        for a, b in itertools.pairwise(sizes):
            bound = 1.0 / np.sqrt(a)
            ws.append(rng.uniform(-bound, bound, (a, b)))
            bs.append(rng.uniform(-bound, bound, b))
        return Network(tuple(ws), tuple(bs), activation)

    def _act(self, z: Array) -> Array:
        return np.maximum(z, 0.0) if self.activation == "relu" else np.tanh(z)

    def _act_grad(self, z: Array, h: Array) -> Array:
        return (z > 0.0).astype(z.dtype) if self.activation == "relu" else 1.0 - h * h

    def hidden(self, x: Array) -> Array:
        """Activations of the last hidden layer (the features a closed-form adaptation uses)."""
        h = x
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            h = self._act(h @ w + b)
        return h

    def forward(self, x: Array) -> Array:
        return self.hidden(x) @ self.weights[-1] + self.biases[-1]

    def loss_and_grads(self, x: Array, y: Array) -> tuple[float, tuple[Array, ...], tuple[Array, ...]]:
        """Mean squared error over all elements (torch's mse_loss) and its gradients."""
        zs, hs = [], [x]
        h = x
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            z = h @ w + b
            h = self._act(z)
            zs.append(z)
            hs.append(h)
        out = h @ self.weights[-1] + self.biases[-1]
        err = out - y
        loss = float(np.mean(err * err))
        delta = 2.0 * err / err.size
        gw: list[Array] = []
        gb: list[Array] = []
        for layer in range(len(self.weights) - 1, -1, -1):
            gw.append(hs[layer].T @ delta)
            gb.append(delta.sum(axis=0))
            if layer > 0:
                delta = (delta @ self.weights[layer].T) * self._act_grad(zs[layer - 1], hs[layer])
        return loss, tuple(reversed(gw)), tuple(reversed(gb))

    def sgd(self, x: Array, y: Array, alpha: float, steps: int) -> Network:
        """The paper's adaptation: `steps` plain gradient steps of size alpha from these weights.

        A step size too large for the data diverges; the last finite weights are kept then, so
        an adaptation never hands NaN weights to the flight."""
        net = self
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(steps):
                loss, gw, gb = net.loss_and_grads(x, y)
                nxt = replace(net, weights=tuple(w - alpha * g for w, g in zip(net.weights, gw, strict=True)),
                              biases=tuple(b - alpha * g for b, g in zip(net.biases, gb, strict=True)))
                if not np.isfinite(loss) or not nxt.is_finite():
                    break
                net = nxt
        return net

    def ridge_last_layer(self, x: Array, y: Array, lam: float) -> Network:
        """Closed-form adaptation: the last layer that minimises
        |[φ, 1] W - y|^2 + λ |W - W0|^2, with W0 the current (meta-learned) last layer."""
        phi = np.hstack([self.hidden(x), np.ones((len(x), 1))])
        w0 = np.vstack([self.weights[-1], self.biases[-1][None, :]])
        a = phi.T @ phi + lam * np.eye(phi.shape[1])
        w = w0 + np.linalg.solve(a, phi.T @ (y - phi @ w0))
        return replace(self, weights=(*self.weights[:-1], w[:-1]), biases=(*self.biases[:-1], w[-1]))

    def is_finite(self) -> bool:
        return all(np.isfinite(a).all() for a in (*self.weights, *self.biases))
