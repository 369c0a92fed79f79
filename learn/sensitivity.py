"""Which setup parameters a response determines, from the data: a forward surrogate and its gradients.

The inverse problem is ill-posed: four response numbers cannot pin nineteen parameters, and some
parameters barely move any response. Rather than hide them in an average, every parameter gets two
numbers from a forward surrogate (setup parameters -> log response metrics, trained on the same split):

- ``effect_pct``: the largest change of any feature, in per cent, per standard deviation of the
  parameter (the surrogate's gradient, RMS over the test samples): does the response see it at all?
- ``r_bound``: the correlation the best possible inverse could reach for it if the features were
  known to ``precision`` (1 %), the other parameters compensating as well as the space allows. Locally
  the response is linear in the parameters, y = J u, with features known to within ``precision`` and
  the parameters spread as in the sweep (prior variance s_j^2); the posterior covariance is
  C = (J^T J / precision^2 + diag(1 / s^2))^-1 and R_j^2 = 1 - C_jj / s_j^2 (jointly Gaussian), averaged
  over the test samples. ``r_bound >= 0.99`` is what "the response determines it" means in the
  reports; below that, the parameter is (partly) unobservable and no network can do better.
"""

from __future__ import annotations

import numpy as np
import torch

from learn.inverse import SetupMap, train

PRECISION = 0.01
"""Relative precision to which the response is taken to be known (the closed loop aims at 1-2 %)."""
DETERMINED_R = 0.99


def forward_surrogate(
    parameter_names, feature_names, u: dict[str, np.ndarray], features: dict[str, np.ndarray], *, seed: int, epochs: int
) -> SetupMap:
    """A network from setup parameters (raw) to log features, trained on the train split, stopped on validation."""
    model = SetupMap.build(
        parameter_names, feature_names, hidden=(128, 128), activation="silu", log_inputs=False, towers=False
    )
    train(model, u, {k: np.log(v) for k, v in features.items()}, seed=seed, epochs=epochs)
    return model


def jacobians(model: SetupMap, parameters: np.ndarray, span: np.ndarray) -> np.ndarray:
    """(n, n_features, n_parameters): d log(feature) / d(parameter / span) at each row of ``parameters``."""
    z = model.scale_inputs(parameters).requires_grad_(True)
    network = model.network.eval()
    jac = torch.func.vmap(torch.func.jacrev(network))(z).detach().numpy()  # d standardised out / d standardised in
    out_std = np.array(model.schema["output_std"])[None, :, None]
    in_std = np.array(model.schema["input_std"])[None, None, :]
    return jac * out_std / in_std * span[None, None, :]


def identifiability(
    model: SetupMap, parameters: np.ndarray, span: np.ndarray, *, precision: float = PRECISION
) -> dict[str, np.ndarray]:
    """Per parameter ``effect_pct``, ``r_bound`` and ``strongest`` (the feature it moves most) at ``parameters``
    (n, n_parameters); ``span`` (n_parameters,) is each parameter's range in the space."""
    jac = jacobians(model, parameters, span)
    prior_var = np.var(parameters / span, axis=0)
    effect = np.sqrt(np.mean(jac**2, axis=0)) * np.sqrt(prior_var)[None, :]  # (n_features, n_parameters)
    fisher = np.einsum("nfi,nfj->nij", jac, jac) / precision**2
    posterior = np.linalg.inv(fisher + np.diag(1.0 / prior_var)[None])
    ratio = np.mean(np.diagonal(posterior, axis1=1, axis2=2), axis=0) / prior_var
    return {
        "effect_pct": 100 * effect.max(axis=0),
        "strongest": np.array(model.schema["outputs"], dtype=object)[effect.argmax(axis=0)],
        "r_bound": np.sqrt(np.clip(1 - ratio, 0, 1)),
    }
