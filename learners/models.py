"""Networks of the supervised motion policies (thesis section 4.1 and Appendix B).

:class:`ThesisMLP` is the thesis network: ``in_features -> hidden x depth (ReLU) -> n_actions``
logits (the softmax of the thesis lives in the cross-entropy loss; acting takes the argmax, which
is the same with or without it). Defaults give the thesis architecture ``4 -> 256 x 4 -> 4 | 5``.

Options beyond the thesis (named variants of issue 5; the defaults are the thesis):

* ``inputs="normalized"``: each coordinate mapped to ``[-1, 1]`` by the map extent
  (``y / height * 2 - 1``, ``x / width * 2 - 1``), a fixed (not learned) transform;
* ``inputs="relative"``: the normalised coordinates plus the evader-minus-pursuer offset
  ``(e - p) / extent`` (6 features into the first layer);
* ``inputs="lattice"``: the normalised coordinates plus each player's position inside its
  subcell, ``frac(c * res) * 2 - 1`` per coordinate (8 features; ``res`` is stored with the
  architecture). A game that starts off the cell centres keeps its offsets (every move is one
  subcell long), and its exact optimal moves depend on them (:mod:`pe_game.offset_game`); a
  network on raw coordinates must learn that sawtooth function itself. Not affine, so it does not
  fold into the thesis architecture;
* ``hidden`` and ``depth``: wider / deeper nets; ``hidden`` may also be a sequence of widths
  (Appendix B's ``4-20-100-20-5`` is ``hidden=(20, 100, 20)``), in which case ``depth`` is ignored.

The observation is always the thesis input ``[e_y, e_x, p_y, p_x]`` in unit coordinates, float32
``(N, 4)``; transforms happen inside the module, so a checkpoint acts on raw observations.
:meth:`ThesisMLP.architecture` is a JSON-able dict from which :func:`build_model` rebuilds the
same module (the checkpoint metadata stores it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

INPUT_MODES = ("raw", "normalized", "relative", "lattice")
#: input modes whose transform is affine (they fold into a raw, thesis-architecture network)
AFFINE_INPUT_MODES = ("raw", "normalized", "relative")


class ThesisMLP(nn.Module):
    """Fully connected ReLU network from observations to action logits.

    Args:
        n_actions: output width (4 evader, 5 pursuer).
        hidden: width of every hidden layer, or a sequence of widths (then ``depth`` is ignored).
        depth: number of hidden layers when ``hidden`` is an int.
        in_features: observation width (4 for the thesis inputs).
        inputs: ``"raw"`` (thesis), ``"normalized"``, ``"relative"`` or ``"lattice"`` (see the
            module docstring); all but ``raw`` need ``in_features == 4``.
        extent: ``(height, width)`` of the map in unit cells, used by the input transforms.
        res: subcells per unit cell, used by ``inputs="lattice"``.

    Attributes:
        body: the ``nn.Sequential`` of linear and ReLU layers (last layer linear, logits).
    """

    def __init__(
        self,
        n_actions: int,
        hidden: int | Sequence[int] = 256,
        depth: int = 4,
        in_features: int = 4,
        inputs: str = "raw",
        extent: Sequence[float] = (1.0, 1.0),
        res: int = 1,
    ):
        super().__init__()
        if inputs not in INPUT_MODES:
            raise ValueError(f"inputs {inputs!r}: must be one of {', '.join(INPUT_MODES)}")
        if inputs != "raw" and in_features != 4:
            raise ValueError(f"inputs {inputs!r} needs in_features = 4, got {in_features}")
        widths = [int(hidden)] * int(depth) if isinstance(hidden, int) else [int(w) for w in hidden]
        if not widths or min(widths) < 1 or n_actions < 1:
            raise ValueError(
                f"hidden {hidden!r} / depth {depth!r} / n_actions {n_actions!r}: must be positive"
            )
        self.n_actions = int(n_actions)
        self.widths = widths
        self.in_features = int(in_features)
        self.inputs = inputs
        ext = torch.tensor([float(extent[0]), float(extent[1])] * 2, dtype=torch.float32)
        if (ext <= 0).any():
            raise ValueError(f"extent {list(extent)!r}: must be positive")
        self.register_buffer("extent", ext)
        if isinstance(res, bool) or not isinstance(res, int) or res < 1:
            raise ValueError(f"res {res!r}: must be an integer >= 1")
        self.res = res
        first = in_features + {"relative": 2, "lattice": 4}.get(inputs, 0)
        layers: list[nn.Module] = []
        for w in widths:
            layers += [nn.Linear(first, w), nn.ReLU()]
            first = w
        layers.append(nn.Linear(first, self.n_actions))
        self.body = nn.Sequential(*layers)

    def transform(self, obs: torch.Tensor) -> torch.Tensor:
        """The first layer's input for observations ``(N, in_features)``."""
        if self.inputs == "raw":
            return obs
        scaled = obs / self.extent
        if self.inputs == "normalized":
            return scaled * 2 - 1
        if self.inputs == "lattice":
            sub = obs * self.res
            return torch.cat([scaled * 2 - 1, (sub - torch.floor(sub)) * 2 - 1], dim=1)
        return torch.cat([scaled * 2 - 1, scaled[:, 0:2] - scaled[:, 2:4]], dim=1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits ``(N, n_actions)`` for float32 observations ``(N, in_features)``."""
        return self.body(self.transform(obs))

    @torch.no_grad()
    def folded(self) -> ThesisMLP:
        """An equivalent ``inputs="raw"`` network: the input transform (affine in the observation
        for every mode) folded into the first linear layer. Outputs agree up to float rounding;
        a ``normalized`` or ``relative`` net is thus a thesis-architecture net, reparametrised.
        Raises ``ValueError`` for ``inputs="lattice"`` (not affine)."""
        if self.inputs not in AFFINE_INPUT_MODES:
            raise ValueError(f"inputs {self.inputs!r}: not an affine transform; it does not fold into a raw network")
        out = ThesisMLP(
            self.n_actions,
            tuple(self.widths),
            in_features=self.in_features,
            extent=self.extent[:2].tolist(),
        )
        state = {k: v for k, v in self.state_dict().items() if k != "extent"}
        if self.inputs == "raw":
            out.load_state_dict(state | {"extent": out.extent})
            return out.eval()
        rest = {k: v for k, v in state.items() if not k.startswith("body.0.")}
        missing = out.load_state_dict(rest, strict=False).missing_keys
        assert sorted(missing) == ["body.0.bias", "body.0.weight", "extent"], missing
        # transform(x) = A x + c (affine); first layer W (A x + c) + b = (W A) x + (W c + b)
        zero = torch.zeros(1, self.in_features)
        c = self.transform(zero)[0].double()
        A = (self.transform(torch.eye(self.in_features)).double() - c).T  # (features, in_features)
        w, b = self.body[0].weight.double(), self.body[0].bias.double()
        out.body[0].weight.copy_((w @ A).float())
        out.body[0].bias.copy_((w @ c + b).float())
        return out.eval()

    def architecture(self) -> dict:
        """JSON-able description; ``build_model(m.architecture())`` rebuilds the same module."""
        uniform = len(set(self.widths)) == 1
        arch = {
            "class": "ThesisMLP",
            "n_actions": self.n_actions,
            "hidden": self.widths[0] if uniform else list(self.widths),
            "depth": len(self.widths),
            "in_features": self.in_features,
            "inputs": self.inputs,
            "extent": [float(v) for v in self.extent[:2].tolist()],
        }
        if self.inputs == "lattice":
            arch["res"] = self.res
        return arch


def build_model(arch: Mapping) -> ThesisMLP:
    """The module an :meth:`ThesisMLP.architecture` dict describes (fresh weights)."""
    if arch.get("class") != "ThesisMLP":
        raise ValueError(f"architecture class {arch.get('class')!r}: only 'ThesisMLP' is known")
    hidden = arch["hidden"]
    return ThesisMLP(
        n_actions=int(arch["n_actions"]),
        hidden=hidden if isinstance(hidden, int) else tuple(hidden),
        depth=int(arch.get("depth", 4)),
        in_features=int(arch.get("in_features", 4)),
        inputs=str(arch.get("inputs", "raw")),
        extent=tuple(arch.get("extent", (1.0, 1.0))),
        res=int(arch.get("res", 1)),
    )


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
