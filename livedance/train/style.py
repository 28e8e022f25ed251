"""A genre-style term for training: does a chunk of the generated dance move like its song's genre?

The band, speed and rhythm terms compare each chunk with the true dance of that chunk, and a
network that cannot tell the genres apart meets them best with the average dance (run E8: every
waltz danced as a rumba). This term asks for the genre itself. ``StyleCritic`` is a small
multinomial logistic regression over motion features of a chunk, fitted before the first epoch on
the training songs' *real* motion only (in the network's own pose channels, so nothing of the
evaluation's classifier, its windows or its held-out songs is used), and frozen. In training the
term is its cross-entropy on the generated chunk against the genre of the chunk's song: what
moves like a waltz to the critic costs little in a waltz, whatever its frame-by-frame match.

The features of a chunk of ``window`` frames (all differentiable, ``features``):

- the log mean and log spread of the mean joint speed, of the feet's, the hands' and the head's;
- the log mean and log spread of the root's step length and turn per frame, each taken from
  its training mean (the channels are normalised: ``x * std`` is the value less its mean; a
  waltz travels and turns around the floor, a rumba stays on its spot);
- the autocorrelation of the mean joint speed at lags 1 .. ``window // 2`` (the metre).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from livedance.skeleton import Skeleton

GROUPS = {"feet": ("foot",), "hands": ("arm", "hand"), "head": ("head",)}
L2 = 1e-2  # weight decay of the critic's regression (standardised features)
STEPS = 400  # full-batch LBFGS iterations of its fit
HOP = 5  # frames between the real windows it is fitted on
EPS = 1e-4  # floor inside the logarithms (skeleton units per frame)


def joint_speeds(joints: torch.Tensor, eps: float = 1e-10) -> torch.Tensor:
    """(B, T, J, D) joint positions -> (B, T-1, J): each joint's step length per frame."""
    step = joints[:, 1:] - joints[:, :-1]
    return ((step * step).sum(-1) + eps).sqrt()


def autocorrelation(s: torch.Tensor, lags: range, eps: float = 1e-10) -> torch.Tensor:
    """(B, N) -> (B, len(lags)): the autocorrelation of each centred series at ``lags``; a lag of
    N or more (nothing to compare) gives 0."""
    d = s - s.mean(1, keepdim=True)
    var = (d * d).sum(1) + eps
    n = d.shape[1]
    ac = [
        (d[:, lag:] * d[:, :-lag]).sum(1) / var if lag < n else d.new_zeros(len(d)) for lag in lags
    ]
    return torch.stack(ac, 1)


class StyleCritic:
    """Frozen genre critic over chunks of ``window`` frames of normalised pose channels."""

    def __init__(
        self, skeleton: Skeleton, pose_std: np.ndarray, window: int, n_genres: int
    ) -> None:
        self.J, self.D = skeleton.n_joints, skeleton.dim
        self.window = int(window)
        self.lags = max(1, self.window // 2)
        self.std = torch.from_numpy(np.asarray(pose_std, np.float32).copy())
        names = list(skeleton.joint_names)
        self.groups = []
        for keys in GROUPS.values():
            idx = [i for i, n in enumerate(names) if any(n.startswith(k) for k in keys)]
            self.groups.append(torch.tensor(idx or list(range(self.J))))
        self.root = skeleton.has_root and len(pose_std) >= self.J * self.D + 4
        n = 2 * (1 + len(GROUPS)) + (4 if self.root else 0) + self.lags
        self.mean = torch.zeros(n)
        self.scale = torch.ones(n)
        self.weight = torch.zeros(n, n_genres)
        self.bias = torch.zeros(n_genres)

    @staticmethod
    def _log_stats(x: torch.Tensor) -> list[torch.Tensor]:
        return [torch.log(x.mean(1) + EPS), torch.log(x.std(1) + EPS)]

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, P) normalised pose channels -> (B, n_features), over the last ``window`` frames."""
        x = x[:, -self.window :] * self.std
        B, T, _ = x.shape
        speed = joint_speeds(x[..., : self.J * self.D].reshape(B, T, self.J, self.D))
        s = speed.mean(-1)
        feats = self._log_stats(s)
        for idx in self.groups:
            feats += self._log_stats(speed[..., idx].mean(-1))
        if self.root:
            r = x[..., self.J * self.D : self.J * self.D + 4]  # root_dx, root_y, root_dz, dyaw
            travel = (r[..., 0] ** 2 + r[..., 2] ** 2 + 1e-10).sqrt()  # from the mean step
            feats += self._log_stats(travel) + self._log_stats(r[..., 3].abs())
        ac = autocorrelation(s, range(1, self.lags + 1))
        return torch.cat([torch.stack(feats, 1), ac], 1)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        return ((self.features(x) - self.mean) / self.scale) @ self.weight + self.bias

    def __call__(self, out: torch.Tensor, genre: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Mean cross-entropy of the critic on chunks ``out`` (B, T, P) against ``genre`` (B,);
        chunks with an unknown channel in their last ``window`` frames count for nothing."""
        if out.shape[1] < self.window:
            return out.new_zeros(())
        known = mask[:, -self.window :].all(-1).all(-1).to(out.dtype)
        ce = torch.nn.functional.cross_entropy(self.logits(out), genre, reduction="none")
        return (ce * known).sum() / known.sum().clamp(min=1.0)

    def fit(
        self, poses: Sequence[torch.Tensor], masks: Sequence[torch.Tensor], genres: Sequence[int]
    ):
        """Fit on real sequences of normalised pose channels (T, P), every genre weighing the same.
        Returns the share of the fitting windows it names right."""
        xs, ys = [], []
        for p, m, g in zip(poses, masks, genres):
            starts = [
                s
                for s in range(0, len(p) - self.window + 1, HOP)
                if bool(m[s : s + self.window].all())
            ]
            if starts:
                xs.append(self.features(torch.stack([p[s : s + self.window] for s in starts])))
                ys += [g] * len(starts)
        if not xs:
            return float("nan")
        x = torch.cat(xs).detach().double()
        y = torch.tensor(ys)
        self.mean, self.scale = x.mean(0), x.std(0) + 1e-6
        xn = (x - self.mean) / self.scale
        k = self.weight.shape[1]
        counts = torch.bincount(y, minlength=k).double()
        cw = len(y) / (k * counts.clamp(min=1.0))
        w = torch.zeros(x.shape[1], k, dtype=torch.float64, requires_grad=True)
        b = torch.zeros(k, dtype=torch.float64, requires_grad=True)
        opt = torch.optim.LBFGS([w, b], max_iter=STEPS, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            ce = torch.nn.functional.cross_entropy(xn @ w + b, y, weight=cw)
            loss = ce + 0.5 * L2 * (w * w).sum()
            loss.backward()
            return loss

        opt.step(closure)
        self.mean, self.scale = self.mean.float(), self.scale.float()
        self.weight, self.bias = w.detach().float(), b.detach().float()
        pred = (xn.float() @ self.weight + self.bias).argmax(1)
        return float((pred == y).double().mean())
