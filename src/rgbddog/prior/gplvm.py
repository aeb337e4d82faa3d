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
    """(N, q), (M, q) -> (N, M) kernel exp(log_var) * exp(-|a - b|^2 / (2 exp(log_len)^2))."""
    d2 = torch.cdist(a, b).pow(2)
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

    def _forward(self, node: Node):
        """-> (latents of node (N, q), NLL of its subtree)."""
        if node.children:
            parts = [self._forward(c) for c in node.children]
            y = torch.cat([p[0] for p in parts], 1)
            nll = sum(p[1] for p in parts)
        else:
            y, nll = node.data, 0.0
        x = node.latents(y)
        return x, nll + gp_nll(x, y, node.kernel(x))

    def init(self):
        def init_node(node):
            if node.children:
                y = torch.cat([init_node(c) for c in node.children], 1).detach()
            else:
                y = node.data
            node.init(y)
            return node.latents(y).detach()
        init_node(self.root)

    def loss(self) -> torch.Tensor:
        x, nll = self._forward(self.root)
        return nll + 0.5 * (x ** 2).sum()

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
    def training_latents(self) -> dict[str, torch.Tensor]:
        """Every node's latent points (N, q) at the fitted parameters."""
        out = {}

        def rec(node):
            if node.children:
                y = torch.cat([rec(c) for c in node.children], 1)
            else:
                y = node.data
            out[node.name] = node.latents(y)
            node._y_fit = y
            return out[node.name]
        rec(self.root)
        return out

    @torch.no_grad()
    def reconstruct(self, node: Node, x_star: torch.Tensor) -> torch.Tensor:
        """GP posterior mean of the node's data at latent points x_star (M, q) -> (M, D)."""
        lat = self.training_latents()[node.name]
        K = node.kernel(lat)
        k = rbf(x_star, lat, node.log_len, node.log_var)
        return k @ torch.linalg.solve(K, node._y_fit)
