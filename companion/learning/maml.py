"""Meta-training on torch.func: MAML (Finn et al. 2017) and a closed-form last-layer variant.

One task per fault. An episode adapts on K consecutive samples of one flight (as in flight:
the first K samples, or a pruned history) and is scored on later samples of the same flight.
- `gradient`: the paper's MAML. Inner loop: `inner_steps` SGD steps of size alpha through
  torch.func.grad (second order by default; first order detaches the inner gradients), vmapped
  over the tasks of a meta-batch; outer loop: Adam with step beta and gradient clipping.
- `closed_form`: the last layer is solved by ridge regression on the network's features with a
  meta-learned prior (the last layer itself) and regularizer λ (ALPaCA, Neural-Fly's least
  squares); the features, the prior and log λ are meta-learned through the solve.
- `pretrain`: the multi-task baseline, the same network fit to all tasks' data at once.
The result is exported as numpy arrays (companion.learning.model); torch never flies.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from torch import nn
from torch.func import functional_call, grad, vmap
from tqdm import tqdm

from companion.learning.config import LearningConfig
from companion.learning.features import FeatureSet
from companion.learning.model import Adaptation, Model
from companion.learning.network import Network

Array = npt.NDArray[np.float64]
TaskData = list[list[tuple[Array, Array]]]  # per task, per flight: (x, y)
MODES = ("gradient", "closed_form", "pretrain")


def make_module(sizes: tuple[int, ...], activation: str) -> nn.ModuleDict:
    """The torch definition of companion.learning.network.Network: body (hidden layers), head."""
    act: type[nn.Module] = nn.ReLU if activation == "relu" else nn.Tanh
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes[:-1]):
        layers += [nn.Linear(a, b), act()]
    return nn.ModuleDict({"body": nn.Sequential(*layers), "head": nn.Linear(sizes[-2], sizes[-1])})


class _Forward(nn.Module):
    """forward(x) = head(body(x)); functional_call swaps in any parameter dictionary."""

    def __init__(self, core: nn.ModuleDict) -> None:
        super().__init__()
        self.core = core

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.core["head"](self.core["body"](x))
        return out


def to_network(params: dict[str, torch.Tensor], sizes: tuple[int, ...], activation: str) -> Network:
    """torch Linear weights are (out, in); the numpy network stores (in, out)."""
    names = _layer_names(sizes)
    ws = tuple(params[f"{n}.weight"].detach().double().numpy().T.copy() for n in names)
    bs = tuple(params[f"{n}.bias"].detach().double().numpy().copy() for n in names)
    return Network(ws, bs, activation)


@dataclass
class Episodes:
    """Per-task flights as standardized tensors, and the sampler of K-then-later episodes."""

    flights: list[list[tuple[torch.Tensor, torch.Tensor]]]
    support: int
    query: int
    span: int  # the query comes from the `span` steps after the support
    rng: np.random.Generator
    first_probability: float = 0.5  # in flight, the first adaptation uses a flight's first K

    def sample(self, n_tasks: int) -> tuple[torch.Tensor, ...]:
        tasks = self.rng.choice(len(self.flights), size=n_tasks,
                                replace=n_tasks > len(self.flights))
        xs, ys, xq, yq = [], [], [], []
        for t in tasks:
            x, y = self.flights[t][int(self.rng.integers(len(self.flights[t])))]
            n = len(x)
            start = (0 if self.rng.uniform() < self.first_probability
                     else int(self.rng.integers(0, n - self.support - self.query + 1)))
            later = np.arange(start + self.support, min(n, start + self.support + self.span))
            pick = self.rng.choice(later, size=self.query, replace=False)
            xs.append(x[start:start + self.support])
            ys.append(y[start:start + self.support])
            xq.append(x[pick])
            yq.append(y[pick])
        return torch.stack(xs), torch.stack(ys), torch.stack(xq), torch.stack(yq)


def standardization(data: TaskData) -> tuple[Array, Array, Array, Array]:
    x = np.concatenate([fx for task in data for fx, _ in task])
    y = np.concatenate([fy for task in data for _, fy in task])
    # a floor keeps a constant input (a term that never varies) from dividing by zero
    return x.mean(0), np.maximum(x.std(0), 1e-6), y.mean(0), np.maximum(y.std(0), 1e-9)


def episodes(data: TaskData, norm: tuple[Array, Array, Array, Array], cfg: LearningConfig,
             rng: np.random.Generator) -> Episodes:
    xm, xsd, ym, ysd = norm
    span = max(cfg.query_span, cfg.query)
    need = cfg.support + span
    flights = []
    for task in data:
        usable = [(torch.tensor((x - xm) / xsd, dtype=torch.float32),
                   torch.tensor((y - ym) / ysd, dtype=torch.float32))
                  for x, y in task if len(x) >= need]
        if usable:
            flights.append(usable)
    if not flights:
        raise ValueError(f"no flight has the {need} samples an episode needs (support + query)")
    return Episodes(flights, cfg.support, cfg.query, span, rng, cfg.first_probability)


def from_network(net: Network, names: list[str]) -> dict[str, torch.Tensor]:
    """The inverse of to_network (float32 leaves that require grad)."""
    out = {}
    for name, w, b in zip(names, net.weights, net.biases, strict=True):
        out[f"{name}.weight"] = torch.tensor(w.T.copy(), dtype=torch.float32, requires_grad=True)
        out[f"{name}.bias"] = torch.tensor(b.copy(), dtype=torch.float32, requires_grad=True)
    return out


def _layer_names(sizes: tuple[int, ...]) -> list[str]:
    return [f"core.body.{2 * i}" for i in range(len(sizes) - 2)] + ["core.head"]


def meta_train(data: TaskData, fs: FeatureSet, cfg: LearningConfig, mode: str, *, dt: float,
               iterations: int | None = None, progress: bool = True, init: Model | None = None,
               validate: Callable[[Model], float] | None = None,
               validate_every: int = 250) -> tuple[Model, dict[str, float]]:
    """Train a model of `mode` on per-task data; returns it and training metrics.

    `init` starts from another model's weights (meta-training on top of multi-task
    pretraining); its normalization is kept so the weights keep their meaning. With
    `validate` (a loss on held-out flights), the best checkpoint is kept, the start included:
    meta-training on top of pretraining can then only improve on it where it is measured."""
    if mode not in MODES:
        raise ValueError(f"unknown training mode {mode!r} (known: {', '.join(MODES)})")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    sizes = (fs.n_in, *cfg.hidden, fs.n_out)
    norm = standardization(data) if init is None else (init.x_mean, init.x_std, init.y_mean,
                                                       init.y_std)
    ep = episodes(data, norm, cfg, rng)
    module = _Forward(make_module(sizes, cfg.activation))
    params = {k: v.detach().clone().requires_grad_(True) for k, v in module.named_parameters()}
    if init is not None:
        params = from_network(init.net, _layer_names(sizes))
    log_lam = torch.tensor(math.log(cfg.lambda_init), requires_grad=True)
    trainable = [*params.values()] + ([log_lam] if mode == "closed_form" else [])
    lr = cfg.pretrain_lr if mode == "pretrain" else cfg.beta
    opt = torch.optim.Adam(trainable, lr=lr)
    n_iter = iterations or (cfg.pretrain_iterations if mode == "pretrain" else cfg.iterations)
    step = _pretrain_step(data, norm, cfg, rng, module) if mode == "pretrain" else \
        _meta_step(module, cfg, mode, ep, log_lam)
    def snapshot() -> Model:
        adaptation = Adaptation("closed_form" if mode == "closed_form" else "gradient",
                                cfg.alpha, cfg.adapt_steps, float(torch.exp(log_lam).item()))
        return Model(fs, to_network(params, sizes, cfg.activation), *norm, dt=dt,
                     adaptation=adaptation)

    best: tuple[float, int, Model] | None = None
    losses = []
    bar = tqdm(range(n_iter + 1), desc=f"{mode} {fs.name}", disable=not progress,
               file=sys.stderr, mininterval=1.0)
    for it in bar:
        if validate is not None and (it % validate_every == 0 or it == n_iter):
            model = snapshot()
            score = validate(model)
            if best is None or score < best[0]:
                best = (score, it, model)
        if it == n_iter:
            break
        loss = step(params)
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        torch.nn.utils.clip_grad_norm_(trainable, cfg.grad_clip)
        opt.step()
        losses.append(loss.item())
        if it % 100 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-100:]):.4f}")
    metrics = {"final_loss": float(np.mean(losses[-100:])), "iterations": float(n_iter)}
    if best is None:
        return snapshot(), metrics
    metrics.update(best_iteration=float(best[1]), best_validation=best[0])
    return best[2], metrics


def _meta_step(module: _Forward, cfg: LearningConfig, mode: str, ep: Episodes,
               log_lam: torch.Tensor) -> Callable[[dict[str, torch.Tensor]], torch.Tensor]:
    def loss_fn(p: dict[str, torch.Tensor], x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return F.mse_loss(functional_call(module, p, (x,)), y)

    def adapted(p: dict[str, torch.Tensor], xs: torch.Tensor, ys: torch.Tensor) -> dict[str, torch.Tensor]:
        for _ in range(cfg.inner_steps):
            g = grad(loss_fn)(p, xs, ys)
            if cfg.first_order:
                g = {k: v.detach() for k, v in g.items()}
            p = {k: p[k] - cfg.alpha * g[k] for k in p}
        return p

    def gradient_task(p: dict[str, torch.Tensor], xs: torch.Tensor, ys: torch.Tensor,
                      xq: torch.Tensor, yq: torch.Tensor) -> torch.Tensor:
        return loss_fn(adapted(p, xs, ys), xq, yq)

    body: nn.Module = module.core["body"]

    def features(p: dict[str, torch.Tensor], x: torch.Tensor) -> torch.Tensor:
        sub = {k[len("core.body."):]: v for k, v in p.items() if k.startswith("core.body.")}
        h = functional_call(body, sub, (x,))
        return torch.cat([h, torch.ones(*h.shape[:-1], 1)], dim=-1)

    def closed_form_task(p: dict[str, torch.Tensor], xs: torch.Tensor, ys: torch.Tensor,
                         xq: torch.Tensor, yq: torch.Tensor) -> torch.Tensor:
        phi = features(p, xs)
        w0 = torch.cat([p["core.head.weight"].T, p["core.head.bias"][None, :]], dim=0)
        a = phi.T @ phi + torch.exp(log_lam) * torch.eye(phi.shape[-1])
        w = w0 + torch.linalg.solve(a, phi.T @ (ys - phi @ w0))
        return F.mse_loss(features(p, xq) @ w, yq)

    task = gradient_task if mode == "gradient" else closed_form_task

    def step(p: dict[str, torch.Tensor]) -> torch.Tensor:
        xs, ys, xq, yq = ep.sample(cfg.meta_batch)
        return vmap(task, in_dims=(None, 0, 0, 0, 0))(p, xs, ys, xq, yq).mean()

    return step


def _pretrain_step(data: TaskData, norm: tuple[Array, Array, Array, Array], cfg: LearningConfig,
                   rng: np.random.Generator, module: nn.Module
                   ) -> Callable[[dict[str, torch.Tensor]], torch.Tensor]:
    xm, xsd, ym, ysd = norm
    x = torch.tensor((np.concatenate([fx for t in data for fx, _ in t]) - xm) / xsd,
                     dtype=torch.float32)
    y = torch.tensor((np.concatenate([fy for t in data for _, fy in t]) - ym) / ysd,
                     dtype=torch.float32)

    def step(p: dict[str, torch.Tensor]) -> torch.Tensor:
        idx = torch.as_tensor(rng.integers(0, len(x), cfg.pretrain_batch))
        return F.mse_loss(functional_call(module, p, (x[idx],)), y[idx])

    return step
