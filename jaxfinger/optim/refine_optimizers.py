"""The optimisers refinement offers (Adam with its rate as data, L-BFGS with a zoom line
search) and the check of `refine(optimizer=...)`. Imports optax.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

#: Adam in the logit space, its learning rate data (`optax.inject_hyperparams`): one compiled
#: step serves every learning rate. Default rate 1e-2 (about 1 % of a box per step at its
#: centre).
DEFAULT_OPTIMIZER = optax.inject_hyperparams(optax.adam)(learning_rate=1e-2)
DEFAULT_LEARNING_RATE = 1e-2

#: L-BFGS (memory 10) with optax's zoom line search (strong Wolfe, at most 20 trial steps,
#: first trial step 1): for smooth costs. Each refinement step is one L-BFGS update, its line
#: search evaluating value and gradient at every trial point.
LBFGS = optax.lbfgs(
    memory_size=10,
    linesearch=optax.scale_by_zoom_linesearch(
        max_linesearch_steps=20, initial_guess_strategy="one"
    ),
)

#: Optimizer names `refine(optimizer=...)` accepts besides an optax transformation.
OPTIMIZERS = ("adam", "lbfgs")


def check_optimizer(optimizer, learning_rate=None, gradient: str = "autodiff") -> str:
    """Validate `refine`'s `optimizer`; its kind: "adam" (None or "adam"), "lbfgs", "custom".

    Raises:
      ValueError: an unknown name, a learning rate with a custom optax optimizer, or
        `gradient="smoothed"` with L-BFGS.
    """
    if optimizer is None or (isinstance(optimizer, str) and optimizer == "adam"):
        return "adam"
    if isinstance(optimizer, str):
        if optimizer == "lbfgs":
            if gradient == "smoothed":
                raise ValueError(
                    "gradient='smoothed' does not work with optimizer='lbfgs' (its line search "
                    "needs the exact gradient); use 'autodiff' or 'auto' (Adam where smoothed)"
                )
            return "lbfgs"
        raise ValueError(
            f"optimizer must be one of {list(OPTIMIZERS)} or an optax GradientTransformation, "
            f"got {optimizer!r}"
        )
    if not (hasattr(optimizer, "init") and hasattr(optimizer, "update")):
        raise ValueError(
            f"optimizer must be one of {list(OPTIMIZERS)} or an optax GradientTransformation, "
            f"got {type(optimizer).__name__}"
        )
    if learning_rate is not None:
        raise ValueError("learning_rate sets the default optimizer's rate; not with optimizer")
    return "custom"


def init_opt_state(optimizer, y0, learning_rate: float, dtype):
    """The optimiser's state at `y0`: the default Adam's learning rate set as data, and every
    scalar a strong type (as the update returns them: one compilation, not two)."""
    opt_state = optimizer.init(y0)
    if optimizer is DEFAULT_OPTIMIZER:
        opt_state.hyperparams["learning_rate"] = jnp.asarray(learning_rate, dtype)
    # Strong (not weak) scalar types, as the update returns them: one compilation, not two.
    return jax.tree.map(lambda a: jnp.asarray(a, dtype=jnp.asarray(a).dtype), opt_state)
