"""Hierarchical GPLVM (Lawrence and Moore 2007) with kernel back-constraints, in torch.

A node maps its latent points X (N, q) to its data Y (N, D) through a GP with an RBF
kernel, p(Y | X) = prod_d N(Y[:, d] | 0, K(X) + noise I). A leaf's data are pose
features; a parent's data are its children's latents, concatenated. The root's
latents have a unit Gaussian prior. Back-constraints: each node's latents are a
kernel regression of its own data, X = K_bc(Y, Y) A (similar data -> nearby latents),
so the free parameters are the A's and the kernels' log-hyperparameters.

This is the model's core (training and the posterior mean); the dog hierarchy, the
fitting to predicted joints (paper Eq. 1) and the CLI are still to come (issue 6).
Shapes are in the docstrings; all rows of every node are the same N training poses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch


def rbf(a: torch.Tensor, b: torch.Tensor, log_len: torch.Tensor, log_var: torch.Tensor) -> torch.Tensor:
    """(N, q), (M, q) -> (N, M) kernel exp(log_var) * exp(-|a - b|^2 / (2 exp(log_len)^2)).
    torch.cdist's backward is many times slower, so: a Gram matrix (b is a) from explicit differences
    (exact, symmetric, zero diagonal: its Cholesky needs that in float32), others by |a|^2 + |b|^2 - 2 a.b."""
    if a is b:
        d2 = (a[:, None] - a[None]).pow(2).sum(-1)
    else:
        d2 = ((a * a).sum(-1, keepdim=True) + (b * b).sum(-1) - 2.0 * a @ b.T).clamp_min(0.0)
    return torch.exp(log_var) * torch.exp(-0.5 * d2 / torch.exp(2 * log_len))


@dataclass
class Node:
    """One GP of the hierarchy. `data` is set for leaves (N, D); parents take their children's latents."""
    name: str
    latent_dim: int
    children: list["Node"] = field(default_factory=list)
    data: torch.Tensor | None = None

    def init(self, y: torch.Tensor):
        """Back-constraint kernel width from the data's median distance; A from the PCA of y."""
        n = len(y)
        self.bc_len = torch.median(torch.cdist(y, y)[~torch.eye(n, dtype=torch.bool)]).clamp_min(1e-6).item()
        kbc = rbf(y, y, torch.tensor(math.log(self.bc_len)), torch.tensor(0.0))
        yc = y - y.mean(0)
        u, s, _ = torch.linalg.svd(yc, full_matrices=False)
        x0 = u[:, :self.latent_dim] * s[:self.latent_dim] / s[0]            # PCA, scaled to about unit range
        self.A = torch.linalg.lstsq(kbc + 1e-3 * torch.eye(n), x0).solution.requires_grad_(True)
        self.log_len = torch.tensor(0.0, requires_grad=True)
        self.log_var = torch.tensor(0.0, requires_grad=True)
        self.log_noise = torch.tensor(-3.0, requires_grad=True)

    def latents(self, y: torch.Tensor) -> torch.Tensor:
        return rbf(y, y, torch.tensor(math.log(self.bc_len)), torch.tensor(0.0)) @ self.A

    def kernel(self, x: torch.Tensor) -> torch.Tensor:
        return rbf(x, x, self.log_len, self.log_var) + (torch.exp(self.log_noise) + 1e-6) * torch.eye(len(x))

    def params(self):
        return [self.A, self.log_len, self.log_var, self.log_noise]


def gp_nll(x: torch.Tensor, y: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Negative log-likelihood of y (N, D) under N(0, K) per column."""
    L = torch.linalg.cholesky(K)
    alpha = torch.cholesky_solve(y, L)
    return y.shape[1] * torch.log(torch.diagonal(L)).sum() + 0.5 * (y * alpha).sum()


class HGPLVM:
    """A tree of `Node`s; `fit` optimises every back-constraint and kernel jointly (Adam)."""

    def __init__(self, root: Node):
        self.root = root

    def _walk(self, node: Node):
        yield node
        for c in node.children:
            yield from self._walk(c)

    def _propagate(self, node: Node, out: dict, init: bool = False) -> torch.Tensor:
        """Latents of node (N, q), its children's first; out[name] = (data, latents) for every node.
        init: also initialise each node from its data on the way up."""
        y = torch.cat([self._propagate(c, out, init) for c in node.children], 1) if node.children else node.data
        if init:
            node.init(y.detach())
        x = node.latents(y)
        out[node.name] = (y, x)
        return x

    def init(self):
        with torch.no_grad():
            self._propagate(self.root, {}, init=True)

    def loss(self) -> torch.Tensor:
        out = {}
        x_root = self._propagate(self.root, out)
        nodes = {n.name: n for n in self._walk(self.root)}
        nll = sum(gp_nll(x, y, nodes[name].kernel(x)) for name, (y, x) in out.items())
        return nll + 0.5 * (x_root ** 2).sum()

    def fit(self, iters: int = 300, lr: float = 0.02, progress=None) -> list[float]:
        self.init()
        params = [p for n in self._walk(self.root) for p in n.params()]
        opt = torch.optim.Adam(params, lr=lr)
        history = []
        for it in range(iters):
            opt.zero_grad()
            loss = self.loss()
            loss.backward()
            opt.step()
            history.append(loss.item())
            if progress:
                progress(it + 1, iters, history[-1])
        return history

    @torch.no_grad()
    def fitted(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """Every node's (data (N, D), latent points (N, q)) at the fitted parameters."""
        out = {}
        self._propagate(self.root, out)
        return out

    @torch.no_grad()
    def reconstruct(self, node: Node, x_star: torch.Tensor, fitted: dict | None = None) -> torch.Tensor:
        """GP posterior mean of the node's data at latent points x_star (M, q) -> (M, D).
        Pass `fitted()` when reconstructing several nodes, to compute it once."""
        y, lat = (fitted or self.fitted())[node.name]
        k = rbf(x_star, lat, node.log_len, node.log_var)
        return k @ torch.linalg.solve(node.kernel(lat), y)
