"""An ensemble of transition predictors whose disagreement is a novelty signal for other TorchRL agents.

The KL of :class:`~torchrl_cdd.modules.GaussianTransitionModel` is the information gain of one model, and a smooth
model extrapolates smooth dynamics into states it never saw, so its KL barely rises there (docs: "Curiosity in your
own TorchRL agent"). An ensemble measures what the data do not pin down instead: K networks, initialised apart and
trained on the same transitions, agree where transitions have been seen and disagree elsewhere. The variance of
their predictions of o_{t+1} is the epistemic part of the model's uncertainty, the quantity that the paper's
curiosity (Eq. 3 and 4) is meant to reward, without the aleatoric part that a single Gaussian cannot separate from
it.

:class:`TransitionEnsemble` writes that variance at ``("next", "disagreement", latent)``, shaped like a KL entry, so
:class:`~torchrl_cdd.losses.KLCuriosity` and :class:`~torchrl_cdd.losses.KLCuriosityTransform` read it unchanged
(``kl_keys={latent: ("next", "disagreement", latent)}``, ``dkl_max=None``) with the same normalisation, coefficient
and reward keys. :class:`~torchrl_cdd.losses.TransitionEnsembleLoss` trains it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.modules import MLP

from torchrl_cdd import keys
from torchrl_cdd.modules.transition_model import read_transition

__all__ = ["TransitionEnsemble"]


class TransitionEnsemble(TensorDictModuleBase):
    """K MLPs, each predicting o_{t+1} as o_t + f_k(o_t, a_t), run together with ``torch.vmap``.

    Reads ``observation_key``, ``action_key`` and ``("next", observation_key)`` (the last only to check its shape,
    so that one module serves the curiosity and its loss) and writes, for latent ``latent`` (default ``"state"``):

    * ``("next", "ensemble", latent)``: every member's prediction of o_{t+1}, shaped ``[*batch, K, observation_dim]``;
    * ``("next", "disagreement", latent)``: their variance across members averaged over the observation's
      dimensions, ``[*batch, 1]``, detached (a novelty signal, not a path for gradients).

    The members share an architecture and start from independent initialisations, drawn from torch's global
    generator, so ``torch.manual_seed`` fixes them. Their parameters are stacked along a first dimension of size K
    (``TensorDict.from_modules``) and swapped into one parameter-less template for a vmapped call
    (``to_module``), the idiom of tensordict's ``EnsembleModule`` and TorchRL's multi-agent networks; unlike
    ``EnsembleModule``, no unused copy of the parameters is registered, so ``parameters()`` is exactly the members'.

    Args:
        observation_dim: size of the (flat, float) observation. Feed it normalised (order 1), as the disagreement is
            in its units.
        action_dim: size of the action.

    Keyword Args:
        num_members: K, the ensemble's size (default 5, at least 2).
        num_cells: hidden widths of each member (default two layers of 64).
        observation_key: the observation's key at the root (default ``"observation"``).
        action_key: the action's key (default ``"action"``).
        latent: the name in the output keys (default ``"state"``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> model = TransitionEnsemble(2, 1, num_members=3)
        >>> td = TensorDict({"observation": torch.zeros(5, 2), "action": torch.zeros(5, 1),
        ...                  "next": {"observation": torch.ones(5, 2)}}, [5])
        >>> model(td)["next", "ensemble", "state"].shape
        torch.Size([5, 3, 2])
        >>> td["next", "disagreement", "state"].shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        *,
        num_members: int = 5,
        num_cells: tuple[int, ...] = (64, 64),
        observation_key: NestedKey = "observation",
        action_key: NestedKey = keys.ACTION,
        latent: str = "state",
    ) -> None:
        super().__init__()
        for name, value, least in (
            ("observation_dim", observation_dim, 1),
            ("action_dim", action_dim, 1),
            ("num_members", num_members, 2),
        ):
            if not (isinstance(value, int) and value >= least):
                raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")
        self.observation_dim, self.action_dim, self.num_members = observation_dim, action_dim, num_members
        members = [
            MLP(in_features=observation_dim + action_dim, out_features=observation_dim, num_cells=list(num_cells))
            for _ in range(num_members)
        ]
        #: The members' parameters, stacked along a first dimension of size K.
        self.member_parameters = TensorDict.from_modules(*members, as_module=True)
        # The template holds no data (meta tensors) and is not a submodule: each call swaps a member's parameters in.
        template = members[0]
        TensorDict.from_module(template).data.to("meta").to_module(template)
        self.__dict__["_template"] = template
        self.observation_key = unravel_key(observation_key)
        self.action_key = unravel_key(action_key)
        self.latent = latent
        self.in_keys = [self.observation_key, self.action_key, keys.next_key(self.observation_key)]
        self.out_keys = [self.predictions_key, self.disagreement_key]

    @property
    def predictions_key(self) -> NestedKey:
        """``("next", "ensemble", latent)``: the members' predictions of o_{t+1}."""
        return ("next", "ensemble", self.latent)

    @property
    def disagreement_key(self) -> NestedKey:
        """``("next", "disagreement", latent)``: the variance across members, the key the curiosity reads."""
        return ("next", "disagreement", self.latent)

    def _member_forward(self, parameters: TensorDictBase, cause: torch.Tensor) -> torch.Tensor:
        with parameters.to_module(self._template):
            return self._template(cause)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write every member's prediction of o_{t+1} and their disagreement."""
        observation, action, _ = read_transition(self, tensordict)
        cause = torch.cat([observation, action], -1)
        change = torch.vmap(self._member_forward, (0, None))(self.member_parameters, cause)  # [K, *batch, obs]
        predictions = observation.unsqueeze(-2) + change.movedim(0, -2)  # [*batch, K, observation_dim]
        disagreement = predictions.detach().var(-2, correction=0).mean(-1, keepdim=True)
        tensordict.set(self.predictions_key, predictions)
        tensordict.set(self.disagreement_key, disagreement)
        return tensordict
